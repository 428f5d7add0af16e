"""The formats other programs read and write, free of ROS: datagrams, tiles, bags, files."""
