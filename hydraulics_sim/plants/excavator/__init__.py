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
- ``machine.py``: all of it together, and the paper's Table 2 duty cycle.

Not yet (issue 27): a compiled fixed-step solver (the RTF target: Radau runs the 13 s
cycle in about 35 s); the report with plots; the plant contract (config files, signal
table, DBC, sim node, virtual rig); effects and diagnosis cases.
"""
