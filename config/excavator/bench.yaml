# Seed 000's excavator (SAE 2011-01-2278, "Modeling of an Excavator System - Semi Empirical
# Hydraulic Pump Model"): the Casappa MVP60 LS pump (84 cm^3/rev) with its flow and pressure
# compensators, a valve block of three pressure-compensated sections, and a 20-ton class
# front (boom, arm, bucket).
# Every value not given here is the model's default, each with where it comes from:
# hydraulics_sim/plants/excavator/pump.py (PumpDesign, parameters), links.py (Front),
# valve_block.py (the cylinders) and machine.py (cylinder_parameters). Keys:
# hydraulics_sim/plants/excavator/bench.py. Units: SI (angles in rad).
plant: excavator
shaft_speed: 104.72            # rad/s: the paper's 1000 rpm
pump_design:
  pc_set: 2.5e7                # Pa: the PC's setting, 250 bar (chosen; 20 bar under the main relief)
  margin: 1.7e6                # Pa: the FC's margin, about 17 bar (the paper)
initial:                       # rad: the front held at rest here (the paper's Fig. 21 pose is lost)
  boom: 0.349066               # 20 deg above the horizontal
  arm: -1.745329               # -100 deg against the boom
  bucket: -0.872665            # -50 deg against the arm
enabled_effects: []            # none is registered for this plant yet (issue 27)
