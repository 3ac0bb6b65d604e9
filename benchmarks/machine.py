"""The machine a benchmark ran on: cores, CPU model, its vector features and the load."""

from __future__ import annotations

import os
import platform
from pathlib import Path

#: The CPU flags that decide how wide numba's kernels vectorise.
VECTOR_FLAGS = ("sse4_2", "avx", "avx2", "fma", "avx512f", "avx512dq", "avx512vl", "avx512bw")


def machine() -> dict:
    """nproc, CPU model, vector features and 1-minute load average (Linux /proc; else the
    platform's processor string)."""
    info = Path("/proc/cpuinfo")
    text = info.read_text() if info.exists() else ""
    field = {}
    for line in text.splitlines():
        key, _, value = line.partition(":")
        field.setdefault(key.strip(), value.strip())
    flags = set(field.get("flags", "").split())
    return {"nproc": os.cpu_count(), "cpu": field.get("model name") or platform.processor(),
            "vector": " ".join(f for f in VECTOR_FLAGS if f in flags) or "unknown",
            "load_avg_1min": round(os.getloadavg()[0], 2)}


def describe(info: dict) -> str:
    """One line for a benchmark's header."""
    return (f"machine: {info['nproc']} cores, {info['cpu']}, vector {info['vector']}, "
            f"1-min load {info['load_avg_1min']}")
