"""amfea_ros: A-MFEA-RL multitask policy evolution, as a library and a ROS 2 node suite."""

__version__ = "0.1.0"
