"""Real vehicles: FASTSim 3 vehicle import (`python -m evpipe.vehicles import ...`) and runs.

`fastsim_import` translates a FASTSim 3 battery-electric vehicle (YAML) into evpipe configs and
needs no FASTSim; `fastsim_run` runs FASTSim itself (the optional `peers` extra) on evpipe's
cycles, for the peers benchmark and the side-by-side comparison.
"""
