"""Verdicts: each of the paper's numbers against evpipe's, as one row of the verdict table.

A number passes when evpipe's value is within the tolerance of the paper's. A miss is "not
reproducible" when evpipe's own evidence shows that no consistent parameter set gives the paper's
value, and a "fail" otherwise. Evidence is computed only for a miss: a check takes it as a
callable (`Proof`), called at most once.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np
import pandas as pd

from evpipe.paper.facts import PaperFacts

VERDICTS = ("pass", "fail", "not reproducible")
COLUMNS = ["quantity", "paper", "evpipe", "tolerance", "verdict", "reason"]


@dataclass(frozen=True)
class Evidence:
    """evpipe's own case on a paper number it misses: is the number inconsistent, and why."""

    inconsistent: bool
    reason: str


Proof = Evidence | Callable[[], Evidence] | None  # a callable is only called on a miss


class Witness(Protocol):
    """Where the evidence for missed numbers comes from (`evpipe.paper.evidence.ModelWitness`)."""

    def soc_drop(self) -> Evidence: ...
    def power(self) -> Evidence: ...
    def rg(self) -> Evidence: ...
    def mass_floor(self) -> Evidence: ...
    def soc_floor(self) -> Evidence: ...
    def named(self, label: str, key: str) -> Evidence: ...


def row(quantity: str, paper: str, value: str, tolerance: str, ok: bool,
        evidence: Proof = None) -> dict:
    """A verdict row: pass, else not reproducible (evidence says inconsistent) or fail."""
    if not ok and callable(evidence):
        evidence = evidence()
    if ok:
        verdict, reason = "pass", ""
    elif evidence is not None and evidence.inconsistent:
        verdict, reason = "not reproducible", evidence.reason
    else:
        verdict = "fail"
        reason = evidence.reason if evidence is not None else "outside the tolerance"
    return dict(zip(COLUMNS, (quantity, paper, value, tolerance, verdict, reason), strict=True))


def close(quantity: str, paper: float, value: float, tolerance: float,
          evidence: Proof = None, fmt: str = ".4g") -> dict:
    """|value - paper| <= tolerance."""
    ok = bool(np.isfinite(value) and abs(value - paper) <= tolerance)
    return row(quantity, f"{paper:{fmt}}", f"{value:{fmt}}", f"+- {tolerance:g}", ok, evidence)


def at_least(quantity: str, paper: float, value: float) -> dict:
    return row(quantity, f">= {paper:g}", f"{value:.4g}", "-", bool(value >= paper))


def at_most(quantity: str, paper: float, value: float) -> dict:
    return row(quantity, f"<= {paper:g}", f"{value:.4g}", "-", bool(value <= paper))


def inside(quantity: str, band: tuple[float, float], values: pd.Series,
           evidence: Proof = None) -> dict:
    """Every value lies in the paper's band [lo, hi]."""
    lo, hi = float(values.min()), float(values.max())
    ok = bool(len(values) and band[0] <= lo and hi <= band[1])
    return row(quantity, f"{band[0]:g}-{band[1]:g}", f"{lo:.4g}-{hi:.4g}", "band", ok, evidence)


def spans(quantity: str, band: tuple[float, float], values: pd.Series, tolerance: float,
          evidence: Proof = None) -> dict:
    """The values span the paper's range: both ends within the tolerance."""
    lo, hi = float(values.min()), float(values.max())
    ok = bool(abs(lo - band[0]) <= tolerance and abs(hi - band[1]) <= tolerance)
    return row(quantity, f"{band[0]:g}-{band[1]:g}", f"{lo:.4g}-{hi:.4g}",
               f"+- {tolerance:g} at each end", ok, evidence)


def printed(value: float) -> float:
    """Half a unit of the last digit the paper prints: "exact" as far as the paper says."""
    text = repr(float(value))
    decimals = len(text.split(".")[1].rstrip("0")) if "." in text else 0
    return 0.5 * 10.0 ** -decimals


def verdict_table(paper: PaperFacts, wide: pd.DataFrame, front: pd.DataFrame,
                  nedc_duration_s: float, witness: Witness) -> pd.DataFrame:
    """Every checked number. `wide` is indexed by design label; the witness is asked only for
    numbers evpipe misses (once per piece of evidence)."""
    d, o = wide.loc["default"], wide.loc["optimum"]
    lazy, w = _Lazy(), witness
    rows = [
        close("NEDC duration [s]", paper.nedc_duration_s, nedc_duration_s, 0.0),
        close("NEDC distance driven, default [km]", *_pv(paper.nedc_distance_km, d,
                                                          "nedc.distance_km")),
        at_most("NEDC max tracking error, default [km/h]", paper.nedc_tracking_error_kmh,
                d["nedc.max_speed_error_kmh"]),
        *(close(f"battery mass, {k} [kg]", v, wide.loc[k, "battery_mass_kg"], printed(v),
                fmt=".6g") for k, v in paper.battery_mass_kg.items()),
        close("optimum V10 [km/h]", *_pv(paper.optimum.v10_kmh, o, "acceleration.v10_kmh")),
        close("optimum Vmax [km/h]", *_pv(paper.optimum.vmax_kmh, o, "acceleration.vmax_kmh")),
        close("optimum peak power, 250 s test [kW]", *_pv(paper.optimum.peak_power_kw, o,
                                                           "max_speed.peak_power_kw")),
        close("optimum SoC at the end of the 250 s test", *_pv(paper.optimum.soc_end, o,
                                                                "max_speed.soc_end")),
        close("default peak power, 250 s test [kW]", *_pv(paper.default.peak_power_kw, d,
                                                           "max_speed.peak_power_kw")),
        close("default SoC at the end of the 250 s test", *_pv(paper.default.soc_end, d,
                                                                "max_speed.soc_end")),
        at_least("default Vmax [km/h]", paper.default.vmax_min_kmh, d["acceleration.vmax_kmh"]),
        close("battery mass reduction, optimum vs default", paper.mass_reduction[0],
              1 - o["battery_mass_kg"] / d["battery_mass_kg"], paper.mass_reduction[1]),
        row("Pareto designs meeting the constraints", "all",
            f"{int(front['feasible'].sum())} of {len(front)}", "-",
            bool(len(front) and front["feasible"].all())),
        inside("battery mass over the front [kg]", paper.front_battery_mass_kg,
               front["battery_mass_kg"], lazy(w.mass_floor)),
        inside("SoC at the end of the 250 s test over the front", paper.front_soc_end,
               front["max_speed.soc_end"], lazy(w.soc_floor)),
        close("NEDC SoC drop, default", paper.nedc_soc[0] - paper.nedc_soc[1],
              d["nedc.soc_drop"], paper.nedc_soc_tolerance, lazy(w.soc_drop)),
        close(f"NEDC repeats down to SoC {paper.soc_min:g}, default", paper.nedc_repeats[0],
              (paper.nedc_soc[0] - paper.soc_min) / d["nedc.soc_drop"], paper.nedc_repeats[1],
              lazy(w.soc_drop), fmt=".3g"),
        inside("Table 2 peak power P over the front [kW]", paper.table2_peak_power_kw,
               front["max_speed.peak_power_kw"], lazy(w.power)),
    ]
    for label in ("min_mass", "min_gear"):
        for key, name in (("acceleration.v10_kmh", "V10"), ("acceleration.vmax_kmh", "Vmax")):
            rows.append(_constraint_row(paper, wide.loc[label], label, key, name,
                                        lazy(w.named, label, key)))
    rows.append(spans("Table 2 gear ratio range over the front", paper.table2_rg, front["rg"],
                      paper.table2_rg_tolerance, lazy(w.rg)))
    return pd.DataFrame(rows, columns=COLUMNS)


class _Lazy:
    """Deferred, shared calls of evidence functions: each piece of evidence at most once."""

    def __init__(self):
        self.call = functools.cache(lambda method, *args: method(*args))

    def __call__(self, method: Callable[..., Evidence], *args) -> Callable[[], Evidence]:
        return functools.partial(self.call, method, *args)


def _constraint_row(paper: PaperFacts, design: pd.Series, label: str, key: str, name: str,
                    evidence: Proof) -> dict:
    band = paper.constraint_bands[key]
    value = design[key]
    return row(f"{label} ({design['ns']:g}s{design['np']:g}p, Emf {design['emf']:g}, Rg "
               f"{design['rg']:g}) {name} inside the constraint [km/h]",
               f"{band[0]:g}-{band[1]:g} (on the front)", f"{value:.4g}", "band",
               bool(band[0] <= value <= band[1]), evidence)


def _pv(pair, design: pd.Series, key: str) -> tuple[float, float, float]:
    """(paper value, evpipe value, tolerance) from a (value, tolerance) pair."""
    return float(pair[0]), float(design[key]), float(pair[1])
