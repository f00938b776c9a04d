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
# the unmodelled effects (hydraulics_sim/plants/excavator/effects.py) at their typical size;
# a rig's are what the gap diagnosis looks for. Off unless named in enabled_effects.
effects:
  # (what each does to the 12 sensors at 0.5x / 1x / 2x of the size below, on a 12 s
  # identification recording: the held-out gap the diagnosis reads, against its 0.20 % floor)
  fc_friction:                 # the FC spool (6 mm): what the paper's Karnopp model carries.
    # 0.18 / 0.17 / 0.19 %: under the floor at any of these sizes, and flat (with a spool's
    # friction on, the stick-slip puts a run on another of its equally right paths)
    fc_static_friction: 1.0    # N, breakaway
    fc_coulomb_friction: 0.6   # N, sliding
  pc_friction:                 # the PC spool (4 mm): 0.27 / 0.35 / 0.64 %
    pc_static_friction: 1.5    # N
    pc_coulomb_friction: 1.0   # N
  swash_friction:
    # 0.15 / 0.92 % / the plate sticks (117 %): a threshold effect; 150 N read 0.14 %
    swash_coulomb_friction: 400.0   # N on the 25 mm control piston (~8 bar of its pressure)
  compensator_leakage:
    # 0.88 / 2.6 / 25 %
    compensator_leakage: 2.0e-12    # m^3/(s Pa): 0.5 l/min at 250 bar into the control chamber
  entrained_air:               # 1.0 / 2.4 / 4.2 %
    air_fraction: 0.005        # 0.5 % free air at atmospheric pressure
  ls_line_delay:               # 0.66 / 1.5 / 2.9 %
    ls_line_time_constant: 0.02     # s: a long LS hose with the shuttle network's orifices
enabled_effects: []            # the nominal model (the paper's spool friction: fc_friction, pc_friction)
