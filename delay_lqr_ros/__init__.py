"""Delay-compensated discrete LQR control of a shear building, with ROS 2 nodes.

``delay_lqr_ros.core`` holds the numerics (no ROS import); ``delay_lqr_ros.nodes`` holds the
ROS 2 plant, controller, delay and recorder nodes built on it.
"""
