"""The ROS 2 nodes: thin rclpy shells over ``umanip_ros.core``, one node class per module."""
