# The paper's battery (Fig. 3): Vb = Ns * OCV(SoC), no internal resistance.
n_series: 80
n_parallel: 5
soc_init: 0.8
internal_resistance_ohm: 0.0
