# The paper's own motor equations (Figs 9-10) in steady-state phasor form: V = a Vb / 2 in phase
# with E, I = (V - E) / (R + j we (L - M)), Pe = v . i, C = min(min(Pmax, Pe) / wm, Cmax).
# With the voltage in phase with E, real power flows only through R, so this reading needs a
# small reactance: R and L here differ from pmsm_foc (assumed values, documented in the README).
defaults:
  - pmsm_foc
  - _self_
kind: pmsm_phasor
resistance_ohm: 0.1
inductance_h: 0.00004
mutual_inductance_h: 0.00001
