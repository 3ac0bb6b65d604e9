"""evpipe: preliminary design of electric vehicles (simulate, optimise, store, report)."""

__version__ = "0.1.0"

from evpipe._source import configure_numba  # noqa: E402  (before any kernel is compiled)

configure_numba()

from evpipe.config import load_config  # noqa: E402
from evpipe.sim.api import SimResult, model_hash, simulate, validate  # noqa: E402

__all__ = ["SimResult", "__version__", "load_config", "model_hash", "simulate", "validate"]
