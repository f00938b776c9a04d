"""hydraulics_ctrl: swash-plate angle and pump pressure controllers (ROS-free laws and
the control loop), the open-loop scenario player, and their nodes. Above hydraulics_sim,
below hydraulics_can (.importlinter)."""
