"""Seed 000: the load-sensing pump with flow and pressure compensators on an excavator
(Casappa MVP60, SAE 2011-01-2278); issue 27.

- ``layout.py``: the pump's state, input and parameter vectors, every slot named with its unit;
- ``pump.py``: the load-sensing pump on its test stand (the paper's Fig. 13): the flow and
  pressure compensators as white-box spool valves (1)-(5), the grey-box swash plate
  balance (6)/(7) with the 0.644 correction, the drain orifice and the end stop; the
  compiled right-hand side and ``simulate`` (scipy's Radau);
- ``valve_block.py``: the pump driving the valve block (three sections with ideal
  pressure compensators, the shuttle network's LS pressure) and the boom, arm and bucket
  cylinders, their rods under imposed forces;
- ``links.py``: the front as a planar three-link chain (Euler-Lagrange, gravity, the
  cylinders' lever arms from their attachment geometry, the soil on the bucket's tip);
- ``machine.py``: all of it together, and the paper's Table 2 duty cycle;
- ``solver.py``: the compiled Rosenbrock-W solver (the drive train's method), ~18x real
  time on Table 2;
- ``bench.py``: a bench file (``config/excavator/bench.yaml``) -> the model's arrays;
- ``plant.py``: the step-by-step adapter the sim node and the virtual rig run: the three
  section openings (an operator's joystick) and the enable in, twelve sensors out;
- ``scenarios.py``: Table 2 as commands, and the open-loop identification strokes;
- ``effects.py``: the unmodelled effects (the FC's and PC's friction, swash friction,
  compensator leakage, entrained air, the LS line's lag), each off exactly at neutral;
- ``diagnosis.py``: the plant as the gap diagnosis sees it.

Not yet (issue 27): excavator cases scored in the blinded benchmark (its own rig works
through ``./hil bench diagnosis --plant excavator``, ~14 min a 12 s case), a variant rig
for it, and a controller.
"""

# the plant's config files (config/): its signal table, its CAN protocol, its default bench file
SIGNALS = "excavator/signals.yaml"
DBC = "excavator/rig.dbc"
BENCH = "excavator/bench.yaml"
# its identification scenario, (duration [s], dt [s], seed) -> (T, command_names) (open_loop_node)
SCENARIO = "hydraulics_sim.plants.excavator.scenarios:identification"
# its gap diagnosis (hydraulics_sim.diagnosis.model.DiagnosisModel)
DIAGNOSIS = "hydraulics_sim.plants.excavator.diagnosis:ExcavatorDiagnosis"
