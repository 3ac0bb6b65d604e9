"""Peers: FASTSim 3 NEDC simulations per second against evpipe full evaluations per second.

FASTSim side: its battery-electric Renault Zoe ZE50 R135 (a FASTSim resource) over evpipe's NEDC
trace, `SimDrive.run()` with trace misses recorded rather than raised, history off, one process.
evpipe side: the paper's study per design (NEDC + acceleration + max_speed, fast path), designs
drawn from the Table 1 box, as benchmarks/throughput.py measures it. Both in one run, one machine.
Runs when FASTSim is importable (the optional `peers` extra); otherwise it says so and prints a
JSON line with `skipped: true`.
"""

from __future__ import annotations

import argparse
import json
import time

from machine import describe, machine
from tabulate import tabulate
from throughput import config, designs, timed

from evpipe.vehicles import fastsim_run

FASTSIM_VEHICLE = "2022_Renault_Zoe_ZE50_R135.yaml"


def fastsim_per_s(n_runs: int) -> tuple[float, bool]:
    """FASTSim NEDC simulations per second (SimDrive built and run each time), trace met."""
    veh = fastsim_run.vehicle(FASTSIM_VEHICLE)
    veh.set_save_interval(None)
    cyc, params = fastsim_run.cycle("nedc"), fastsim_run.sim_params()
    met = fastsim_run.simulate(veh, cyc, params).to_dict()["veh"]["state"]["cyc_met_overall"]
    start = time.perf_counter()
    for _ in range(n_runs):
        fastsim_run.simulate(veh, cyc, params)
    return n_runs / (time.perf_counter() - start), bool(met)


def skipped(reason: str) -> None:
    print(f"peers: skipped: {reason}")
    print(json.dumps({"benchmark": "peers", "skipped": True, "reason": reason, **machine()}))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--fastsim-runs", type=int, default=20)
    parser.add_argument("--designs", type=int, default=10_000)
    args = parser.parse_args()
    try:
        version = fastsim_run.version()
    except ImportError as exc:
        skipped(str(exc))
        return
    fastsim_rate, met = fastsim_per_s(args.fastsim_runs)
    cfg = config("sim.path=fast")  # the full study (NEDC + performance tests) per design
    evpipe_rate = args.designs / timed(cfg, designs(args.designs, "table1"))
    row = {"fastsim_nedc_per_s": round(fastsim_rate, 1), "fastsim_trace_met": met,
           "evpipe_evaluations_per_s": round(evpipe_rate, 1),
           "ratio": round(evpipe_rate / fastsim_rate, 1)}
    print(tabulate([row], headers="keys", tablefmt="github"))
    print(f"FASTSim {version}: {FASTSIM_VEHICLE} over NEDC; evpipe: {args.designs} designs, each "
          "evaluation the paper's study (NEDC + acceleration + max_speed)")
    print(describe(machine()))
    print(json.dumps({"benchmark": "peers", "skipped": False, "fastsim_version": version,
                      "fastsim_vehicle": FASTSIM_VEHICLE, "cycle": "nedc",
                      "evpipe_designs": args.designs, **row, **machine()}))


if __name__ == "__main__":
    main()
