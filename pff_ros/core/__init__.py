"""The ROS-free science core: parts, fields, lifted forces, discrete arrays, dynamics,
strategies.  Everything here runs on numpy, shapely and scipy alone."""
