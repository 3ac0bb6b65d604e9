"""Simulation: parameter packing, the numba kernel and the public `simulate` API."""
