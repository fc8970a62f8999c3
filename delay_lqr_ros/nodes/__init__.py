"""ROS 2 nodes: plant, controller, delay and recorder (thin wrappers around the core)."""
