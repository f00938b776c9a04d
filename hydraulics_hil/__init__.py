"""hydraulics_hil: what the three cores share (signal table, config files) and
the project's tools (main job, benchmarks, node runner).

The cores live in ``hydraulics_sim`` (plant), ``hydraulics_ctrl`` (controllers)
and ``hydraulics_can`` (rig protocol). Nothing in this package's top level
imports rclpy; ROS-only helpers are in ``hydraulics_hil.ros``.
"""
__version__ = "0.1.0"
