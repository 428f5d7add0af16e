"""
``python -m skin_reflex``: one module per verb group, each adding its verbs to the parser.

``demo`` and ``explore`` start the system as processes (``bringup.system``); ``record``,
``replay`` and ``bag-info`` work on rosbag2 bags (``cli.bag``: ``bag-info`` imports
neither rclpy's nodes nor the simulator nor matplotlib); ``map compare``, ``map rebuild``
and ``map rename-joints`` work on map files (``cli.map``); ``params`` writes the
parameter file and the parameters' doc (``cli.params``). Each module imports what a verb
needs when it runs.
"""
