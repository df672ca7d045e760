"""ROS 2 nodes: virtual accelerometer streams, MCAP recording and playback."""
