"""pff_ros: programmable force fields for distributed manipulation (Böhringer, Donald,
MacDonald, IJRR 1999) as a ROS-free core (:mod:`pff_ros.core`) and thin ROS 2 nodes."""

__version__ = "0.1.0"
