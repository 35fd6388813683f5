"""Tools to inspect and record a running ROS 2 graph: ``ctr topic ...`` and ``ctr bag ...``.

The ``ros2`` CLI and rosbag2 are not installable from the ROS wheels, so these modules give the same
behaviour on rclpy alone (topics) and on the ``rosbags`` library (bags):

- :mod:`.messages`  type names <-> message classes, YAML/dict <-> message (no rclpy node needed)
- :mod:`.graph`     a hidden CLI node in its own context, topic discovery, QoS matched to publishers,
  a drain loop that takes every queued message per wake-up, Ctrl-C/SIGTERM handling
- :mod:`.topic`     ``topic list/info/echo/pub/hz``
- :mod:`.typestore` rosbags type store that knows every type on the graph, custom ones included
- :mod:`.record`    :class:`~.record.Recorder`: raw CDR bytes into a rosbag2 directory (MCAP)
- :mod:`.bag`       ``bag info`` and reading a bag's topics back
- :mod:`.plot`      ``bag plot``: the Fig. 4.12 tracking plot and the tracking-error summary
"""
