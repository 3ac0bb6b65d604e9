"""`make bench`: every benchmark in turn, each printing its table and JSON line."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
BENCHMARKS = [
    ["throughput.py", "--batch", "1", "100", "1000", "10000", "--json"],
    ["latency.py"],
    ["cold_start.py"],  # paper_default with numba's cache empty, then cached
    ["accuracy.py", "--n", "1000", "--json"],  # default against forward at dt 0.01 s
    ["step_cost.py"],  # forward kernel ns per design step, one core
    ["scaling.py"],
    ["memory.py"],     # also the fast path's throughput at a batch of 100,000
    ["memory.py", "--path", "forward"],  # ... and the forward kernel's
    ["peers.py"],            # FASTSim 3 against evpipe, when the peers extra is installed
    ["fastsim_compare.py"],  # the Zoe in FASTSim and evpipe side by side (peers extra)
    ["study.py"],            # the NSGA-II study wall time, end to end
    ["abc_nedc.py"],         # one NEDC with motor=pmsm_abc
    ["analyses.py"],         # robustness, Sobol' indices, abc verification: budgets
]


def main() -> int:
    failed = []
    for script, *args in BENCHMARKS:
        print(f"== {script} {' '.join(args)}", flush=True)
        if subprocess.run([sys.executable, str(HERE / script), *args]).returncode:
            failed.append(script)
    if failed:
        print(f"failed: {', '.join(failed)}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
