"""Side by side: one imported car in FASTSim 3 and in evpipe over NEDC, UDDS, HWFET and WLTC 3b.

`python benchmarks/fastsim_compare.py [--vehicle zoe_ze50] [evpipe overrides ...]` prints, per
cycle, battery-terminal and positive-wheel energy per km from both tools and evpipe's difference
in %, then a JSON line with the machine and versions. FASTSim runs the car's source vehicle
without its cabin, HVAC and battery thermal models (what evpipe imports), on evpipe's traces, with
trace misses recorded. Needs the `peers` extra.
"""

from __future__ import annotations

import argparse
import json
import platform

import pandas as pd
from machine import describe, machine
from tabulate import tabulate
from throughput import config

import evpipe
from evpipe.vehicles import fastsim_run
from evpipe.vehicles.write import imported_source

CYCLES = ("nedc", "udds", "hwfet", "wltc3b")
EVPIPE_METRICS = {"energy_wh_per_km": "terminal", "wheel_energy_pos_wh_per_km": "wheel_pos",
                  "distance_km": "distance_km"}


def fastsim_side(resource: str) -> pd.DataFrame:
    """FASTSim's figures per cycle (rows) for the car's source vehicle, thermal models removed."""
    veh = fastsim_run.without_thermal(fastsim_run.vehicle(resource))
    rows = {}
    for name in CYCLES:
        run = fastsim_run.energy(fastsim_run.simulate(veh, fastsim_run.cycle(name)))
        rows[name] = {"terminal": run["terminal_wh_per_km"],
                      "wheel_pos": run["wheel_pos_wh_per_km"],
                      "distance_km": run["distance_km"], "trace_met": run["trace_met"]}
    return pd.DataFrame(rows).T


def evpipe_side(vehicle: str, overrides: list[str]) -> pd.DataFrame:
    """evpipe's figures per cycle for `vehicle=<name>` (one design: the config itself)."""
    cfg = config(f"vehicle={vehicle}", f"scenario=[{','.join(CYCLES)}]", "sim.path=forward",
                 *overrides)
    metrics = evpipe.simulate(cfg, pd.DataFrame(index=[0])).metrics
    table = metrics[metrics["metric"].isin(EVPIPE_METRICS) & metrics["scenario"].isin(CYCLES)]
    return table.pivot(index="scenario", columns="metric", values="value").rename(
        columns=EVPIPE_METRICS).loc[list(CYCLES)]


def side_by_side(fs: pd.DataFrame, ev: pd.DataFrame) -> pd.DataFrame:
    return pd.DataFrame({"fastsim_terminal_wh_per_km": fs["terminal"],
                         "fastsim_wheel_pos_wh_per_km": fs["wheel_pos"],
                         "fastsim_distance_km": fs["distance_km"],
                         "fastsim_trace_met": fs["trace_met"],
                         "evpipe_terminal_wh_per_km": ev["terminal"],
                         "terminal_diff_pct": 100.0 * (ev["terminal"] / fs["terminal"] - 1.0),
                         "evpipe_wheel_pos_wh_per_km": ev["wheel_pos"],
                         "wheel_pos_diff_pct": 100.0 * (ev["wheel_pos"] / fs["wheel_pos"] - 1.0),
                         "evpipe_distance_km": ev["distance_km"]})


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--vehicle", default="zoe_ze50", help="an imported car (conf/vehicle/)")
    parser.add_argument("overrides", nargs="*", help="evpipe config overrides for its side")
    args = parser.parse_args()
    try:
        version = fastsim_run.version()
    except ImportError as exc:
        print(f"fastsim_compare: skipped: {exc}")
        return
    resource = imported_source(args.vehicle)
    table = side_by_side(fastsim_side(resource), evpipe_side(args.vehicle, args.overrides))
    print(f"vehicle={args.vehicle} (FASTSim {version} resource {resource}, thermal models off)")
    print(tabulate(table.round(3), headers="keys", tablefmt="github"))
    print(f"FASTSim {version}, evpipe {evpipe.__version__}, Python {platform.python_version()}; "
          f"{describe(machine())}")
    print(json.dumps({"benchmark": "fastsim_compare", "vehicle": args.vehicle,
                      "fastsim_resource": resource, "fastsim_version": version,
                      "evpipe_version": evpipe.__version__, "python": platform.python_version(),
                      "evpipe_overrides": args.overrides,
                      "rows": json.loads(table.to_json(orient="index")), **machine()}))


if __name__ == "__main__":
    main()
