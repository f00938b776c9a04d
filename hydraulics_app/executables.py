"""The project's executables: name -> ``module:function``.

setup.py turns these into console scripts (installed into lib/hydraulics_hil/
so that ``ros2 run hydraulics_hil <name>`` finds them); ``./hil run <name>``
starts them from the venv. This file must import nothing: setup.py reads it.
"""
EXECUTABLES = {
    "sim_node": "hydraulics_sim.sim_node:main",
    "controller_node": "hydraulics_ctrl.controller_node:main",
    "open_loop_node": "hydraulics_ctrl.open_loop_node:main",
    "virtual_rig": "hydraulics_can.virtual_rig:main",
    "can_bridge": "hydraulics_can.bridge_node:main",
    "recorder": "hydraulics_hil.recorder_node:main",
    "player": "hydraulics_hil.player_node:main",
    "bag_to_csv": "hydraulics_hil.csvio:main",
    "csv_to_bag": "hydraulics_hil.csvio:main_to_bag",
    "replay": "hydraulics_sim.replay:main",
    "rig_recordings": "hydraulics_app.rig_recordings:main",
    "lockstep_hil": "hydraulics_can.lockstep_hil:main",
    "diagnose": "hydraulics_sim.diagnosis.cli:main",
    "rig_reset": "hydraulics_hil.reset_tool:main",
}
