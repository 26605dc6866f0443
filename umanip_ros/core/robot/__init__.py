"""The KUKA LBR iiwa 7: model and kinematics, controllers, the pybullet world (layer 2)."""
