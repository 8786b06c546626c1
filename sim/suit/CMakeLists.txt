# sim/suit/: the virtual suit hardware: sensor placements on the model, the magnetic environment and the IMU synthesis (kinetrack_sim_suit). Filled in by the suit work.
