"""ROS 2 nodes of fsmc_ros: one rclpy Node subclass per module, each with its own main()."""
