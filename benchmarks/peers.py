"""Peers: FASTSim simulations per second against evpipe designs per second on the same NEDC.

Runs only when `import fastsim` works (the optional `peers` extra); otherwise it prints that it
is skipped and why, and a JSON line with `skipped: true`.
"""

from __future__ import annotations

import json
import tempfile
import time
from pathlib import Path

from tabulate import tabulate
from throughput import config, designs, machine, timed

from evpipe.scenarios import cycles

N_FASTSIM = 20
N_EVPIPE = 10_000
FASTSIM_VEHICLE = "2016_TOYOTA_Prius_Two.yaml"  # a resource shipped with FASTSim 3


def _fastsim_per_s(fsim) -> float:
    """FASTSim 3 simulations of the NEDC per second (one process), vehicle from its resources."""
    nedc = cycles.nedc()
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "nedc.csv"
        rows = zip(nedc.time_s, nedc.speed_mps, strict=True)
        path.write_text("time_seconds,speed_meters_per_second\n"
                        + "".join(f"{t},{v}\n" for t, v in rows))
        cyc = fsim.Cycle.from_file(str(path))
    veh = fsim.Vehicle.from_resource(FASTSIM_VEHICLE)
    fsim.SimDrive(veh, cyc).walk()
    start = time.perf_counter()
    for _ in range(N_FASTSIM):
        fsim.SimDrive(veh, cyc).walk()
    return N_FASTSIM / (time.perf_counter() - start)


def main() -> None:
    try:
        import fastsim as fsim
    except ImportError as exc:
        reason = f"fastsim is not installed ({exc}); pip install fastsim to compare"
        print(f"peers: skipped: {reason}")
        print(json.dumps({"benchmark": "peers", "skipped": True, "reason": reason, **machine()}))
        return
    try:
        fastsim_rate = _fastsim_per_s(fsim)
    except Exception as exc:  # a FASTSim API change must not stop `make bench`
        reason = f"fastsim {getattr(fsim, '__version__', '?')} failed: {exc}"
        print(f"peers: skipped: {reason}")
        print(json.dumps({"benchmark": "peers", "skipped": True, "reason": reason, **machine()}))
        return
    cfg = config("sim.path=fast")  # the full study (NEDC + performance tests) per design
    evpipe_rate = N_EVPIPE / timed(cfg, designs(N_EVPIPE, "table1"))
    row = {"fastsim_sims_per_s": round(fastsim_rate, 1), "evpipe_designs_per_s": round(
        evpipe_rate, 1), "ratio": round(evpipe_rate / fastsim_rate, 1)}
    print(tabulate([row], headers="keys", tablefmt="github"))
    print(json.dumps({"benchmark": "peers", "skipped": False, "cycle": "nedc", **row,
                      **machine()}))


if __name__ == "__main__":
    main()
