"""hydraulics_ctrl: swash-plate angle and pump pressure controllers (pure) and
the controller node. The controllers arrive with issue 4."""
