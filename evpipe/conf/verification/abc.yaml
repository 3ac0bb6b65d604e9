# Verify the picks with the paper's three-phase motor (motor=pmsm_abc, the phase currents
# integrated in time): each pick simulated again over the study's scenarios. The machine stays the
# study's (limits, EMF, inertia, losses); the keys in `circuit` come from the `motor` option (the
# reading and its R, L, M: the paper's in-phase inverter voltage needs pmsm_abc's small
# reactance). Run after a study (`verification=abc`) or on a stored one
# (`mode=verify study=<run_id|latest> verification=abc`).
motor: pmsm_abc
circuit: [kind, resistance_ohm, inductance_h, mutual_inductance_h]
max_rank: 1            # verify each rule's picks of rank <= max_rank
