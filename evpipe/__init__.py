"""evpipe: preliminary design of electric vehicles (simulate, optimise, store, report)."""

__version__ = "0.1.0"

from evpipe._lazy import lazy_names
from evpipe._source import configure_numba  # noqa: E402  (before any kernel is compiled)

configure_numba()

#: The public API by the module that defines it, imported on first use: `import evpipe` stays
#: light for what needs none of it (the report's figure code, command-line help).
_API = {"SimResult": "evpipe.sim.api", "Simulation": "evpipe.sim.api",
        "load_config": "evpipe.config", "model_hash": "evpipe.sim.api",
        "simulate": "evpipe.sim.api", "validate": "evpipe.sim.api"}

__all__ = ["SimResult", "Simulation", "__version__", "load_config", "model_hash", "simulate",
           "validate"]

__getattr__, __dir__ = lazy_names(globals(), _API)
