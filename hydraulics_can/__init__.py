"""hydraulics_can: the rig's CAN protocol (DBC), the bridge node and the virtual
rig. The protocol and nodes arrive with issue 5."""
