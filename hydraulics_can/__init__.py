"""hydraulics_can: the rig's CAN protocol (DBC), the host-side link, the bridge (its
core and its node), the virtual rig and the lockstep HIL. Above hydraulics_ctrl and
hydraulics_sim, below hydraulics_app (.importlinter)."""
