"""hydraulics_hil: the shared base, the bottom layer. What the other packages share:
signal tables (``signals``), config lookup (``paths``), the command gate and arming
(``commands``), bag/CSV/MCAP I/O, loop statistics, real-time set-up, the ROS helpers
(``ros``) and the recorder and player nodes.

Above it: ``hydraulics_sim`` (plants), ``hydraulics_ctrl`` (controllers),
``hydraulics_can`` (rig), ``hydraulics_app`` (main job, launch, benchmarks); it imports
none of them (.importlinter). Only ``ros``, the ``*_node`` modules and ``reset_tool``
import rclpy.
"""
__version__ = "0.1.0"
