"""The ROS 2 layer every node of the testbed shares (rclpy); the rclpy-free core is acld_core."""
