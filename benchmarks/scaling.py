"""Scaling: cost against the number of designs and against cycle duration (linear fits, PNG)."""

from __future__ import annotations

import json
import tempfile
from pathlib import Path

import matplotlib
import numpy as np
from tabulate import tabulate
from throughput import ROOT, config, designs, machine, timed

from evpipe.scenarios import cycles

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

BATCHES = (250, 500, 1000, 2000, 4000)
REPEATS = (1, 2, 4, 8)  # NEDC laps in one csv cycle
N_DURATION = 500  # designs per duration point
OUT = ROOT / "reports" / "benchmarks" / "scaling.png"


def _fit(x, y) -> dict:
    """Least-squares line y = a + b x and its R^2 (1 = perfectly linear)."""
    b, a = np.polyfit(x, y, 1)
    resid = y - (a + b * np.asarray(x))
    return {"intercept_s": float(a), "slope_s": float(b),
            "r2": float(1 - resid.var() / np.var(y))}


def _lapped_nedc(laps: int, folder: Path) -> Path:
    """A csv cycle of `laps` NEDCs back to back (duration 1180 s per lap)."""
    nedc = cycles.nedc()
    t = np.concatenate([nedc.time_s[:-1] + i * nedc.time_s[-1] for i in range(laps)]
                       + [[laps * nedc.time_s[-1]]])
    v = np.concatenate([nedc.speed_mps[:-1]] * laps + [[nedc.speed_mps[-1]]])
    path = folder / f"nedc_x{laps}.csv"
    path.write_text("time_s,speed_mps\n" + "".join(f"{a},{b}\n" for a, b in zip(t, v, strict=True)))
    return path


def main() -> None:
    feasible = designs(max(BATCHES), "feasible")
    by_n = {path: [timed(config(f"sim.path={path}"), feasible.iloc[:n], repeat=3) for n in BATCHES]
            for path in ("fast", "forward")}
    by_t = {"fast": [], "forward": []}
    with tempfile.TemporaryDirectory() as tmp:
        for laps in REPEATS:
            csv = _lapped_nedc(laps, Path(tmp))
            for path in by_t:
                cfg = config(f"sim.path={path}", "scenario=[csv]", f"scenario.csv.path={csv}")
                by_t[path].append(timed(cfg, feasible.iloc[:N_DURATION], repeat=3))
    duration = [1180.0 * laps for laps in REPEATS]
    fits = {f"{path}_vs_designs": _fit(BATCHES, by_n[path]) for path in by_n}
    fits |= {f"{path}_vs_duration": _fit(duration, by_t[path]) for path in by_t}
    rows = [{"designs": n, **{f"{p}_s": round(by_n[p][i], 3) for p in by_n}}
            for i, n in enumerate(BATCHES)]
    rows += [{"duration_s": d, **{f"{p}_s": round(by_t[p][i], 3) for p in by_t}}
             for i, d in enumerate(duration)]
    print(tabulate(rows, headers="keys", tablefmt="github"))
    _plot(by_n, by_t, duration)
    print(json.dumps({"benchmark": "scaling", "fits": fits, "png": str(OUT), **machine()}))


def _plot(by_n, by_t, duration) -> None:
    OUT.parent.mkdir(parents=True, exist_ok=True)
    fig, (left, right) = plt.subplots(1, 2, figsize=(10, 4))
    for path, style in (("fast", "o-"), ("forward", "s--")):
        left.plot(BATCHES, by_n[path], style, label=path)
        right.plot(duration, by_t[path], style, label=path)
    left.set(xlabel="designs (NEDC + acceleration + max_speed)", ylabel="wall time [s]")
    right.set(xlabel=f"cycle duration [s] (NEDC laps + performance tests, {N_DURATION} designs)",
              ylabel="wall time [s]")
    for ax in (left, right):
        ax.grid(True)
        ax.legend()
    fig.tight_layout()
    fig.savefig(OUT, dpi=120)


if __name__ == "__main__":
    main()
