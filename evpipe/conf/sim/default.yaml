# Forward-facing fixed-step simulation (semi-implicit: forces at the step start, energy at the
# step's mean speed).
dt_s: 0.1
trace_dt_s: 1.0     # sampling interval of recorded traces
# fast: quasi-static pass along the controller's trajectory for designs that can follow a
# cycle, closed-form advance of settled performance tests, forward simulation for the rest
# (agrees with forward within the tolerances of README, "Performance"); forward: the reference,
# every design step by step. Traces are always recorded by the forward simulation.
path: fast
