"""Seed 000: the load-sensing pump with flow and pressure compensators on an excavator
(Casappa MVP60, SAE 2011-01-2278); issue 27.

- ``layout.py``: the pump's state, input and parameter vectors, every slot named with its unit;
- ``pump.py``: the load-sensing pump on its test stand (the paper's Fig. 13): the flow and
  pressure compensators as white-box spool valves (1)-(5), the grey-box swash plate
  balance (6)/(7) with the 0.644 correction, the drain orifice and the end stop; the
  compiled right-hand side and ``simulate`` (scipy's Radau);
- ``valve_block.py``: the pump driving the valve block (three sections with ideal
  pressure compensators, the shuttle network's LS pressure) and the boom, arm and bucket
  cylinders, their rods under imposed forces.

Not yet (issue 27): the 2D excavator links that load the rods and the Table 2 duty cycle;
a compiled fixed-step solver (the RTF target); the plant contract (config files, signal
table, DBC, sim node, virtual rig); effects and diagnosis cases.
"""
