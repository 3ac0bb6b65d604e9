# Variant with a DC internal resistance per cell (2 mOhm: order of magnitude of published DC
# resistance of 20 Ah LFP pouch cells; an assumption, not from the paper).
defaults:
  - ideal
  - _self_
internal_resistance_ohm: 0.002
