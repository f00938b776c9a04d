"""Seed 002 whole: the hydrostatic drive train of a serial hydraulic hybrid, two EP axial
piston units coupled by a high-pressure volume (Zeman, Kemmetmueller, Kugi,
IFAC-PapersOnLine 48-1, 2015, sec. 2.2 and 3, equations (16)-(18)); issue 28.

- ``layout.py``: the state, input and parameter vectors, every slot named with its unit;
- ``model.py``: the numba right-hand side and outputs; each unit is the EP bench's own
  (:func:`hydraulics_sim.plants.ep_bench.model.unit_part`, detailed or reduced);
- ``train.py``: a drive-train file (``config/drive_train/train.yaml``) -> the units' and
  the train's parameters, and ``simulate`` (Radau with the limit stops as events).

Status: the model core and its physics tests (``test/test_drive_train.py``). Not yet a
plant of :data:`hydraulics_sim.plants.PLANTS`: its signal table, DBC, step adapter,
controllers and diagnosis cases are the rest of issue 28.
"""
