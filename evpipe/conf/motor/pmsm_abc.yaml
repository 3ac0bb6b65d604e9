# The paper's motor equations (7)-(12) and Fig. 10 in the time domain (evpipe/sim/abc.py): three
# phase currents under the inverter's voltages a Vb / 2 sin(theta - 2 pi k / 3), the R-L-M
# circuit, Pe = v . i, C = min(min(Pmax, Pe) / wm, Cmax), the electrical angle integrated
# (theta' = p wm, not the paper's sin(we * time)). Same parameters as pmsm_phasor, whose
# steady state it is. The electrical sub-step is chosen automatically: 1/40 of the electrical
# period at wmax (2 pi / (p wmax)) and 1/2 of (L - M) / R, whichever is smaller.
defaults:
  - pmsm_phasor
  - _self_
kind: pmsm_abc
