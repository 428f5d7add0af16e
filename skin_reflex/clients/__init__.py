"""
Programs on the graph's other side, shared by the command line and the tests.

- ``graph_client``: a client of the running graph, as ``ros2 topic echo``, ``ros2 service
  call`` and ``ros2 param set`` are.
- ``bag_session``: record a running session into a rosbag2 bag and play one back, as
  ``ros2 bag record`` and ``ros2 bag play`` do.
- ``map_rebuild``: the tiles of the explorations in a bag, computed again offline.
"""
