# Forward-facing fixed-step simulation (semi-implicit: forces at the step start, energy at the
# step's mean speed).
dt_s: 0.1
trace_dt_s: 1.0     # sampling interval of recorded traces
