"""The testbed's stand-in for ros2cli and rosbag2's verbs (the ``ros2`` command); README.md lists
its modules."""
