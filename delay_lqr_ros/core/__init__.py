"""Numerical core: building model, discretization, LQR gains, stability, simulation.

Nothing here imports rclpy, so the core installs and runs without ROS 2.
"""
