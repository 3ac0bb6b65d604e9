# Forward-facing fixed-step simulation: the PID's exact step, the drive envelope at the step's
# mid or end speed, the regen envelope at its mid speed, energy at the step's mean speed; steps
# in which the controller saturates or leaves saturation, and steps nearing the envelope's zero
# speed, in 16 sub-steps. 0.2 s holds the accuracy box against dt 0.01 s (docs, Performance);
# steps should divide 1 s, the cycles' sampling.
dt_s: 0.2
trace_dt_s: 1.0     # sampling interval of recorded traces
# fast: quasi-static pass along the controller's trajectory for designs that can follow a
# cycle, closed-form advance of settled performance tests, forward simulation for the rest
# (agrees with forward within the tolerances of README, "Performance"); forward: the reference,
# every design step by step. Traces are always recorded by the forward simulation.
path: fast
