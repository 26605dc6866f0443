"""The ROS-free core of umanip_ros: data, models and the curation algorithm on numpy arrays."""
