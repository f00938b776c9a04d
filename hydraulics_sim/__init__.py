"""hydraulics_sim: plant models, unmodelled-effect terms, the solver, the sim
node, and the sim-to-real gap diagnosis. Only ``sim_node`` imports rclpy."""
