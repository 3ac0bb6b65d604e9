"""Scenarios the vehicle is driven over: regulatory driving cycles and user traces."""
