"""umanip_ros: imitation learning from inconsistent demonstrations on a KUKA LBR iiwa 7."""

__version__ = '0.1.0'
