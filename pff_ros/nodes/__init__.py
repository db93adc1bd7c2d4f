"""ROS 2 Jazzy nodes: thin adapters over :mod:`pff_ros.core` (msg_docs/nodes.md)."""
