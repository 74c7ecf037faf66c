"""Bag I/O: rosbag2's metadata of the contract's topics, the writers (sqlite3 via rosbags,
flm's bulk MCAP writer on the format's primitives), the one reader (rosbags, or a record scan
of a cut MCAP), the repair of a cut bag, the hub's frames for viewers. No rclpy."""
