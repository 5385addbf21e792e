"""ROS 2 nodes: thin rclpy adapters over the core; the only package that imports rclpy."""
