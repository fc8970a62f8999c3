"""The recorder node and what it keeps and writes of an episode.

:mod:`.node` is the node (``ros2 run delay_lqr_ros recorder``), :mod:`.log`
the logs it turns into an ``EpisodeResult`` (no rclpy), :mod:`.files` the
``summary.json`` and ``histories.csv`` it writes, and :mod:`.bag` the ROS 2
bag it streams the messages into.
"""
