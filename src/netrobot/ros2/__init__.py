"""ROS 2 robots on the shop's bus with no bridge: netrobot speaks ``rmw_zenoh``'s wire format.

:mod:`~netrobot.ros2.wire` (keys, tokens, attachment, type hashes, CDR), :mod:`~netrobot.ros2.
convert` (netrobot poses and speech to and from ROS 2 messages), :mod:`~netrobot.ros2.node`
(a ROS 2 node on a Zenoh session) and :mod:`~netrobot.ros2.adapter` (the robot client for a
Nav2 robot).
"""
