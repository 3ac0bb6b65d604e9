"""Accuracy: the default simulation against a converged reference (forward path, dt 0.01 s).

`python benchmarks/accuracy.py --n 1000 --json` draws designs from the Table 1 box and from near
the feasible region (half each), simulates them over NEDC, WLTC class 3b, UDDS and the
acceleration and max_speed tests with the default settings and with the reference, and prints
the worst difference per metric against its tolerance, then one JSON line.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
from tabulate import tabulate

sys.path.insert(0, str(Path(__file__).resolve().parent))

from machine import describe, machine  # noqa: E402
from throughput import config, designs  # noqa: E402

import evpipe  # noqa: E402

CYCLES = ("nedc", "wltc3b", "udds")
REFERENCE = ("sim.path=forward", "sim.dt_s=0.01")


def _tolerances() -> dict[str, tuple[float, float]]:
    """Wide column -> (absolute, relative) tolerance."""
    tol = {"acceleration.v10_kmh": (0.2, 0.0), "acceleration.vmax_kmh": (0.1, 0.0),
           "max_speed.max_speed_kmh": (0.1, 0.0), "max_speed.peak_power_kw": (0.5, 0.0),
           "max_speed.soc_end": (0.001, 0.0)}
    for cycle in CYCLES:
        tol |= {f"{cycle}.peak_power_kw": (0.5, 0.0), f"{cycle}.soc_end": (0.001, 0.0),
                f"{cycle}.energy_wh_per_km": (0.0, 0.005),
                f"{cycle}.distance_km": (0.0, 0.001),
                f"{cycle}.max_speed_error_kmh": (0.3, 0.0)}
    return tol


TOLERANCE = _tolerances()


def sample(n: int, seed: int = 0) -> pd.DataFrame:
    """n designs: half uniform over Table 1's box, half near the feasible region."""
    return pd.concat([designs(n - n // 2, "table1", seed), designs(n // 2, "feasible", seed + 1)],
                     ignore_index=True)


def compare(tested: pd.DataFrame, reference: pd.DataFrame) -> list[dict]:
    """Worst difference per metric, and the share of designs beyond the tolerance, over the
    designs both runs simulated to the end."""
    both_ok = (tested["status"] == "ok").to_numpy() & (reference["status"] == "ok").to_numpy()
    rows = []
    for column, (atol, rtol) in TOLERANCE.items():
        a = tested[column].to_numpy(float)[both_ok]
        b = reference[column].to_numpy(float)[both_ok]
        finite = np.isfinite(a) & np.isfinite(b)
        diff = np.abs(a - b)[finite]
        allowed = (atol + rtol * np.abs(b))[finite]
        worst = int(np.argmax(diff / allowed)) if len(diff) else 0
        rows.append({"metric": column, "designs": int(finite.sum()),
                     "outside_pct": float(100.0 * (diff > allowed).mean()) if len(diff) else 0.0,
                     "worst_diff": float(diff[worst]) if len(diff) else 0.0,
                     "allowed": float(allowed[worst]) if len(diff) else atol,
                     "worst_ratio": float(diff[worst] / allowed[worst]) if len(diff) else 0.0})
    return rows


def status_agreement(tested: pd.DataFrame, reference: pd.DataFrame) -> float:
    return float((tested["status"].to_numpy() == reference["status"].to_numpy()).mean())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=1000, help="designs (half per box)")
    parser.add_argument("--json", action="store_true", help="print the JSON line at the end")
    parser.add_argument("overrides", nargs="*",
                        help="config overrides of the tested settings, e.g. sim.dt_s=0.2")
    args = parser.parse_args()
    info = machine()
    print(describe(info))
    table = sample(args.n)
    scenarios = f"scenario=[{','.join(CYCLES)}]"
    start = time.perf_counter()
    tested = evpipe.simulate(config(scenarios, *args.overrides), table).wide()
    tested_s = time.perf_counter() - start
    start = time.perf_counter()
    reference = evpipe.simulate(config(scenarios, *REFERENCE), table).wide()
    reference_s = time.perf_counter() - start
    rows = compare(tested, reference)
    for row in rows:
        row["ok"] = row["worst_ratio"] <= 1.0
    print(tabulate(rows, headers="keys", tablefmt="github", floatfmt=".4g"))
    agreement = status_agreement(tested, reference)
    print(f"status agreement {agreement:.4f}; default {tested_s:.1f} s, reference "
          f"{reference_s:.1f} s for {args.n} designs")
    if args.json:
        print(json.dumps({"benchmark": "accuracy", "designs": args.n,
                          "overrides": args.overrides,
                          "worst_ratio": max(r["worst_ratio"] for r in rows),
                          "all_within": all(r["ok"] for r in rows),
                          "status_agreement": agreement, "rows": rows, **info}))


if __name__ == "__main__":
    main()
