# The inverter of a motor whose efficiency map already includes the power electronics (FASTSim's
# ElectricMachine lumps them): no further loss.
defaults:
  - default
  - _self_
efficiency: 1.0
