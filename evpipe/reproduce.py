"""`python -m evpipe +experiment=paper_reproduction`: the paper's numbers next to evpipe's.

Runs the paper's named designs (stored as a `simulate` run, with traces) and the NSGA-II study
(`evpipe.optimize.main`, its own `optimize` run), then writes `<out_root>/<run_id>/` with
`verdicts.csv`, `report.md` and the paper's Figs 14-21 redrawn with its values marked.

Each verdict follows from the numbers: pass when evpipe's value is within the tolerance of the
paper's; otherwise "not reproducible" when evpipe's own evidence shows that no consistent
parameter set gives the paper's value, and "fail" when it does not. The evidence is computed by
the model: counterfactual scans that tune the one parameter setting a quantity until the paper's
value is met and show which of the paper's other numbers then break.
"""

from __future__ import annotations

import functools
import logging
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle
from omegaconf import DictConfig, OmegaConf, open_dict
from tabulate import tabulate

import evpipe
from evpipe.errors import ConfigError
from evpipe.problem import Problem
from evpipe.runinfo import recorded_run
from evpipe.scenarios import cycles

log = logging.getLogger(__name__)

VERDICTS = ("pass", "fail", "not reproducible")
COLUMNS = ["quantity", "paper", "evpipe", "tolerance", "verdict", "reason"]
NAMED = ("default", "optimum", "min_mass", "min_gear")


@dataclass(frozen=True)
class Evidence:
    """evpipe's own case on a paper number it misses: is the number inconsistent, and why."""

    inconsistent: bool
    reason: str


Proof = Evidence | Callable[[], Evidence] | None  # a callable is only called on a miss


def _row(quantity: str, paper: str, value: str, tolerance: str, ok: bool,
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
    return _row(quantity, f"{paper:{fmt}}", f"{value:{fmt}}", f"+- {tolerance:g}", ok, evidence)


def at_least(quantity: str, paper: float, value: float) -> dict:
    return _row(quantity, f">= {paper:g}", f"{value:.4g}", "-", bool(value >= paper))


def at_most(quantity: str, paper: float, value: float) -> dict:
    return _row(quantity, f"<= {paper:g}", f"{value:.4g}", "-", bool(value <= paper))


def inside(quantity: str, band: tuple[float, float], values: pd.Series,
           evidence: Proof = None) -> dict:
    """Every value lies in the paper's band [lo, hi]."""
    lo, hi = float(values.min()), float(values.max())
    ok = bool(len(values) and band[0] <= lo and hi <= band[1])
    return _row(quantity, f"{band[0]:g}-{band[1]:g}", f"{lo:.4g}-{hi:.4g}", "band", ok, evidence)


def spans(quantity: str, band: tuple[float, float], values: pd.Series, tolerance: float,
          evidence: Proof = None) -> dict:
    """The values span the paper's range: both ends within the tolerance."""
    lo, hi = float(values.min()), float(values.max())
    ok = bool(abs(lo - band[0]) <= tolerance and abs(hi - band[1]) <= tolerance)
    return _row(quantity, f"{band[0]:g}-{band[1]:g}", f"{lo:.4g}-{hi:.4g}",
                f"+- {tolerance:g} at each end", ok, evidence)


# -- evpipe's evidence: counterfactual scans -------------------------------------------------

def _scan(cfg: DictConfig, design: dict, path: str, grid: np.ndarray,
          fixed: dict | None = None) -> pd.DataFrame:
    """Wide metrics of one design with `path` set to each grid value (one batch)."""
    X = pd.DataFrame([{**design, **(fixed or {}), path: float(g)} for g in grid])
    res = evpipe.simulate(cfg, X)
    m = res.metrics.assign(key=res.metrics.scenario + "." + res.metrics.metric)
    wide = m.pivot(index="row", columns="key", values="value").reindex(range(len(grid)))
    return wide.assign(**{path: grid, "status": res.designs["status"].to_numpy()})


def _interval(scan: pd.DataFrame, path: str, key: str, lo: float, hi: float):
    """Smallest and largest grid value whose `key` lies in [lo, hi] (None if none does)."""
    hit = scan[(scan[key] >= lo) & (scan[key] <= hi)]
    return (float(hit[path].min()), float(hit[path].max())) if len(hit) else None


def _first_crossing(scan: pd.DataFrame, path: str, key: str, level: float):
    """First grid value at which `key` reaches `level` (linear interpolation), or None."""
    values, grid = scan[key].to_numpy(float), scan[path].to_numpy(float)
    above = np.flatnonzero(np.nan_to_num(values, nan=-np.inf) >= level)
    if not above.size:
        return None
    i = above[0]
    if i == 0:
        return float(grid[0])
    t = (level - values[i - 1]) / (values[i] - values[i - 1])
    return float(grid[i - 1] + t * (grid[i] - grid[i - 1]))


def soc_drop_evidence(cfg: DictConfig, design: dict, wide: pd.Series, paper) -> Evidence:
    """Energy a 0.13 NEDC drop takes against the wheel energy; and the viscous loss B it
    would need, with what B does to the 250 s test the paper also reports."""
    drop_paper = paper.nedc_soc[0] - paper.nedc_soc[1]
    pack_wh = (design["ns"] * design["np"] * cfg.cell.capacity_ah * cfg.cell.voltage_nominal_v)
    need_wh = drop_paper * pack_wh
    km = wide["nedc.distance_km"]
    wheel_wh = wide["nedc.wheel_energy_pos_wh_per_km"] * km
    battery_wh = wide["nedc.energy_wh_per_km"] * km
    path = "motor.viscous_nm_s_per_rad"
    scan = _scan(cfg, design, path, np.linspace(cfg.motor.viscous_nm_s_per_rad, 1.0, 201))
    b = _first_crossing(scan, path, "nedc.soc_drop", drop_paper)
    target, tol = paper.default.soc_end
    text = (f"a {drop_paper:.2f} drop of the {pack_wh / 1000:.1f} kWh pack is {need_wh / 1000:.2f} "
            f"kWh ({need_wh / km:.0f} Wh/km) while the wheels take {wheel_wh / 1000:.2f} kWh "
            f"({wheel_wh / km:.0f} Wh/km) over NEDC: a {100 * wheel_wh / need_wh:.0f} % efficient "
            f"drive train (evpipe draws {battery_wh / 1000:.2f} kWh)")
    if b is None:
        return Evidence(True, f"{text}; no viscous loss B <= 1 N.m.s/rad reaches it")
    soc_250 = float(np.interp(b, scan[path], scan["max_speed.soc_end"]))
    breaks = abs(soc_250 - target) > tol
    return Evidence(breaks, f"{text}; the B that would give it ({b:.3g} N.m.s/rad) ends the 250 s "
                            f"test at SoC {soc_250:.3f}, not the paper's {target:g}")


def power_evidence(cfg: DictConfig, design: dict, front: pd.DataFrame, problem: Problem,
                   paper) -> Evidence:
    """The front's peak power inside Table 2's other ranges, the battery's maximum power, and
    the torque limit a 151 kW peak would need once every other limit is lifted."""
    lo_kw = paper.table2_peak_power_kw[0]
    cell = cfg.cell
    big_pack_kw = 83 * 5 * cell.current_max_a * cell.voltage_nominal_v / 1000
    path = "motor.torque_max_nm"
    lifted = {"cell.current_max_a": 2000.0, "motor.power_max_w": 1e6,
              "motor.phase_current_max_a": 1e4}
    scan = _scan(cfg, design, path, np.linspace(50.0, 1500.0, 291), lifted)
    cmax = _first_crossing(scan, path, "max_speed.peak_power_kw", lo_kw)
    text = (f"evpipe's front peaks at {front['max_speed.peak_power_kw'].min():.1f}-"
            f"{front['max_speed.peak_power_kw'].max():.1f} kW; at {cell.current_max_a:g} A per "
            f"cell even 83s5p gives at most {big_pack_kw:.0f} kW")
    if cmax is None:
        return Evidence(True, f"{text}; no torque limit up to 1500 N.m reaches {lo_kw:g} kW")
    v10 = float(np.interp(cmax, scan[path], scan["acceleration.v10_kmh"]))
    band = _band(problem, "acceleration.v10_kmh")
    breaks = not band[0] <= v10 <= band[1]
    return Evidence(breaks, f"{text}; with the battery, power and current limits lifted, a "
                            f"{lo_kw:g} kW peak needs Cmax = {cmax:.0f} N.m, and then the "
                            f"optimum's V10 is {v10:.0f} km/h (constraint {band[0]:g}-{band[1]:g})")


def named_design_evidence(cfg: DictConfig, designs: dict, label: str, key: str,
                          problem: Problem, paper) -> Evidence:
    """Range of the parameter setting `key` (Cmax for V10, wmax for Vmax) that puts the named
    design inside the constraint, against the range that gives the optimum its paper value."""
    path, grid = {"acceleration.v10_kmh": ("motor.torque_max_nm", np.arange(40.0, 400.5, 0.5)),
                  "acceleration.vmax_kmh": ("motor.speed_max_rad_s",
                                            np.arange(300.0, 1500.5, 1.0))}[key]
    metric = key.split(".")[1]
    value, tol = getattr(paper.optimum, metric)
    band = _band(problem, key)
    mine = _interval(_scan(cfg, designs[label], path, grid), path, key, *band)
    optimum = _interval(_scan(cfg, designs["optimum"], path, grid), path, key,
                        value - tol, value + tol)
    overlap = (mine is not None and optimum is not None
               and max(mine[0], optimum[0]) <= min(mine[1], optimum[1]))
    return Evidence(not overlap,
                    f"{path} giving {label} {metric} in {band[0]:g}-{band[1]:g}: {_span(mine)}; "
                    f"giving the optimum its {value:g} +- {tol:g}: {_span(optimum)}"
                    + ("" if overlap else " (no common value)"))


def _span(interval) -> str:
    return "none" if interval is None else f"{interval[0]:g}-{interval[1]:g}"


def rg_evidence(cfg: DictConfig, wide_optimum: pd.Series, problem: Problem, paper) -> Evidence:
    """If Vmax is the motor speed limit (wmax rw / Rg), both ends of a Rg range cannot meet c2."""
    wmax, rw = cfg.motor.speed_max_rad_s, cfg.transmission.wheel_radius_m
    v_limit = wmax * rw / wide_optimum["rg"] * 3.6
    speed_limited = abs(wide_optimum["acceleration.vmax_kmh"] - v_limit) <= 0.01 * v_limit
    band = _band(problem, "acceleration.vmax_kmh")
    lo, hi = paper.table2_rg
    ends = [wmax * rw / rg * 3.6 for rg in (lo, hi)]
    ratio = hi / lo
    return Evidence(bool(speed_limited and ratio > band[1] / band[0]),
                    f"evpipe's optimum reaches {wide_optimum['acceleration.vmax_kmh']:.1f} km/h "
                    f"against the speed limit's {v_limit:.1f} (Vmax = wmax rw / Rg); with that "
                    f"wmax, Rg {lo:g} and {hi:g} give {ends[0]:.0f} and {ends[1]:.0f} km/h: their "
                    f"ratio {ratio:.2f} exceeds {band[1]:g}/{band[0]:g} = {band[1] / band[0]:.3f}, "
                    "so no speed limit puts both inside the Vmax constraint")


def _performance_only(cfg: DictConfig, names: tuple[str, ...]) -> DictConfig:
    """`cfg` running only the named performance tests (no driving cycle): the scans below need
    V10, Vmax and the 250 s test, not NEDC."""
    out = cfg.copy()
    with open_dict(out):
        out.scenario = {}
        out.performance = {k: v for k, v in cfg.performance.items() if k in names}
    return out


def _wide(cfg: DictConfig, X: pd.DataFrame) -> pd.DataFrame:
    """`X` with its metrics as `<scenario>.<metric>` columns (one batch; failed designs NaN)."""
    res = evpipe.simulate(cfg, X)
    m = res.metrics.assign(key=res.metrics.scenario + "." + res.metrics.metric)
    wide = m.pivot(index="row", columns="key", values="value").reindex(range(len(X)))
    return pd.concat([X.reset_index(drop=True), wide.reset_index(drop=True)], axis=1)


def light_packs(problem: Problem, cell_kg: float, floor_kg: float) -> list[tuple[int, int]]:
    """The heaviest pack lighter than `floor_kg` for each np inside the problem's bounds.

    For a given np, more cells in series give more battery power (Ns Np Imax OCV) for 0.5 kg a
    cell on a 1.5 t car, so the pack under the floor with the best V10 is one of these."""
    var = {v.name: v for v in problem.variables}
    packs = []
    for n_par in range(int(var["np"].low), int(var["np"].high) + 1):
        ns = min(int(var["ns"].high), int(np.ceil(floor_kg / (n_par * cell_kg))) - 1)
        while ns * n_par * cell_kg >= floor_kg:
            ns -= 1
        if ns >= var["ns"].low:
            packs.append((ns, n_par))
    return packs


CMAX_GRID = np.arange(80.0, 302.0, 2.0)     # motor.torque_max_nm, N.m
IMAX_GRID = np.arange(20.0, 102.0, 2.0)     # cell.current_max_a (and charge), A per cell
LIGHT_EMF = (0.25, 0.5, 1.0, 1.5)           # N.m/A
LIGHT_VMAX_MARGIN = (1.005, 1.01, 1.02, 1.04)  # Rg = wmax rw / (margin x c2's lower bound)


def mass_floor_scan(cfg: DictConfig, designs: dict, problem: Problem, paper) -> pd.DataFrame:
    """The paper's optimum and the packs under the front's floor as the torque limit Cmax (it
    sets V10) and the per-cell current limit (it sets the peak battery power) vary.

    One row per (cmax, imax) at which the light packs are simulated: every Cmax at the config's
    current limit, and every pair of the Cmax x Imax grid that keeps the optimum's V10 at the
    paper's value. Columns: the optimum's v10, vmax, peak_kw and soc_end, and light_v10, the best
    V10 a pack under the floor reaches inside the Vmax constraint (NaN if none meets it), with
    light_pack naming it, and light_feasible, how many light designs meet every constraint
    (c1 and c2; their mass is under c3). Light packs: `light_packs`, Emf in LIGHT_EMF, and Rg
    just inside the speed limit's Vmax bound (the most wheel torque the Vmax constraint
    allows)."""
    floor = float(paper.front_battery_mass_kg[0])
    c2 = _band(problem, "acceleration.vmax_kmh")
    var = {v.name: v for v in problem.variables}
    imax0 = float(cfg.cell.current_max_a)
    opt_cfg = _performance_only(cfg, ("acceleration", "max_speed"))
    grid = [(c, i) for i in IMAX_GRID for c in CMAX_GRID]
    grid += [(c, imax0) for c in CMAX_GRID if imax0 not in IMAX_GRID]
    X = pd.DataFrame([{**designs["optimum"], "motor.torque_max_nm": c, "cell.current_max_a": i,
                       "cell.charge_current_max_a": i} for c, i in grid])
    o = _wide(opt_cfg, X)
    pairs = pd.DataFrame({"cmax": o["motor.torque_max_nm"], "imax": o["cell.current_max_a"],
                          "v10": o["acceleration.v10_kmh"], "vmax": o["acceleration.vmax_kmh"],
                          "peak_kw": o["max_speed.peak_power_kw"],
                          "soc_end": o["max_speed.soc_end"]})
    v10, tol = paper.optimum.v10_kmh
    pairs = pairs[(pairs.imax == imax0) | ((pairs.v10 - v10).abs() <= tol)].reset_index(drop=True)

    speed_limit = cfg.motor.speed_max_rad_s * cfg.transmission.wheel_radius_m * 3.6
    rgs = [float(np.clip(speed_limit / (m * c2[0]), var["rg"].low, var["rg"].high))
           for m in LIGHT_VMAX_MARGIN]
    emfs = [float(np.clip(e, var["emf"].low, var["emf"].high)) for e in LIGHT_EMF]
    light = [(ns, n_par, e, rg) for ns, n_par in light_packs(problem, cfg.cell.mass_kg, floor)
             for e in emfs for rg in rgs]
    L = pd.DataFrame([{"ns": ns, "np": n_par, "emf": e, "rg": rg, "motor.torque_max_nm": c,
                       "cell.current_max_a": i, "cell.charge_current_max_a": i, "pair": k}
                      for k, (c, i) in enumerate(zip(pairs.cmax, pairs.imax, strict=True))
                      for ns, n_par, e, rg in light])
    w = _wide(_performance_only(cfg, ("acceleration",)), L.drop(columns="pair")).assign(
        pair=L["pair"])
    c1 = _band(problem, "acceleration.v10_kmh")
    ok = w[(w["acceleration.vmax_kmh"] >= c2[0]) & (w["acceleration.vmax_kmh"] <= c2[1])]
    feasible = ok[(ok["acceleration.v10_kmh"] >= c1[0]) & (ok["acceleration.v10_kmh"] <= c1[1])]
    pairs["light_feasible"] = feasible.groupby("pair").size().reindex(pairs.index).fillna(0)
    best = ok.loc[ok.groupby("pair")["acceleration.v10_kmh"].idxmax()].set_index("pair")
    pairs["light_v10"] = best["acceleration.v10_kmh"].reindex(pairs.index)
    kg = float(cfg.cell.mass_kg)
    pairs["light_pack"] = [_pack_label(best.loc[k], kg) if k in best.index else ""
                           for k in pairs.index]
    return pairs


def _pack_label(d: pd.Series, cell_kg: float) -> str:
    return (f"{d['ns']:g}s{d['np']:g}p, {d['ns'] * d['np'] * cell_kg:.1f} kg, Emf {d['emf']:g}, "
            f"Rg {d['rg']:.3g}")


def mass_floor_evidence(pairs: pd.DataFrame, front: pd.DataFrame, problem: Problem, paper,
                        current_a: float) -> Evidence:
    """Does a Cmax or per-cell current limit make every pack under the paper's front floor
    infeasible while the optimum keeps its V10, Vmax, peak power and end SoC?

    `pairs` is `mass_floor_scan`'s table. The lightest feasible pack is never dominated (its mass
    is unbeaten), so the paper's floor needs every lighter pack infeasible: their best V10 inside
    the Vmax constraint below c1's lower bound. A pair that does so and keeps the optimum's four
    numbers would reproduce the floor (a fail: evpipe's calibration misses it). The floor is
    inconsistent with the optimum (not reproducible) when every pair keeping the optimum's four
    numbers leaves a light design inside every constraint; a pair that does neither leaves it
    undecided (a fail)."""
    floor, top = (float(x) for x in paper.front_battery_mass_kg)
    c1 = _band(problem, "acceleration.v10_kmh")
    o = paper.optimum
    near = {k: (pairs[k] - value).abs() <= tol for k, (value, tol) in
            (("v10", o.v10_kmh), ("vmax", o.vmax_kmh), ("peak_kw", o.peak_power_kw),
             ("soc_end", o.soc_end))}
    keeps_v10 = near["v10"]
    keeps_all = keeps_v10 & near["vmax"] & near["peak_kw"] & near["soc_end"]
    excluded = ~(pairs["light_v10"] >= c1[0])  # NaN: no light pack meets the Vmax constraint
    row = front.loc[front["battery_mass_kg"].idxmin()]
    text = (f"evpipe's front reaches {row['ns']:g}s{row['np']:g}p ({row['battery_mass_kg']:.1f} "
            f"kg, V10 {row['acceleration.v10_kmh']:.1f}, Vmax {row['acceleration.vmax_kmh']:.1f} "
            f"km/h), inside every constraint, and the lightest feasible pack is never dominated; "
            f"the paper's floor needs every pack under {floor:g} kg to miss V10 >= {c1[0]:g} "
            f"inside the Vmax constraint (heaviest pack for each np, Emf "
            f"{min(LIGHT_EMF):g}-{max(LIGHT_EMF):g}, Rg at the Vmax limit)")
    if front["battery_mass_kg"].max() > top:
        note = (f"; the front's top, {front['battery_mass_kg'].max():.1f} kg, is also above "
                f"{top:g}, inside c3")
    else:
        note = ""
    hit = pairs[keeps_all & excluded]
    if len(hit):
        h = hit.iloc[0]
        return Evidence(False, (
            f"{text}; Cmax = {h.cmax:g} N.m with {h.imax:g} A per cell would do it: the light "
            f"packs' best V10 is {h.light_v10:.1f} km/h while the optimum keeps V10 {h.v10:.2f}, "
            f"Vmax {h.vmax:.1f}, peak {h.peak_kw:.1f} kW, end SoC {h.soc_end:.3f}; evpipe's "
            f"calibration does not use that value{note}"))
    row0 = pairs[pairs.imax == current_a]
    ex0 = row0[excluded.loc[row0.index]]
    if len(ex0):
        e = ex0.loc[ex0.cmax.idxmax()]
        part1 = (f"scanning Cmax at {current_a:g} A per cell, they fall below {c1[0]:g} km/h only "
                 f"for Cmax <= {e.cmax:g} N.m, where the optimum's V10 is {e.v10:.1f} km/h")
    else:
        part1 = (f"scanning Cmax at {current_a:g} A per cell, no Cmax in {CMAX_GRID[0]:g}-"
                 f"{CMAX_GRID[-1]:g} N.m puts them below {c1[0]:g} km/h")
    k0 = row0[keeps_v10.loc[row0.index]]
    if len(k0):
        w = k0.loc[k0.light_v10.idxmin()]
        part1 += (f"; where the optimum keeps {o.v10_kmh[0]:g} +- {o.v10_kmh[1]:g} (Cmax "
                  f"{k0.cmax.min():g}-{k0.cmax.max():g} N.m) a light pack reaches "
                  f"{k0.light_v10.min():.1f}-{k0.light_v10.max():.1f} km/h ({w.light_pack})")
    witnessed = pairs["light_feasible"] > 0
    kv = pairs[keeps_v10]
    scan = (f"scanning Cmax {CMAX_GRID[0]:g}-{CMAX_GRID[-1]:g} N.m with the per-cell limit "
            f"{IMAX_GRID[0]:g}-{IMAX_GRID[-1]:g} A")
    if not keeps_all.any():
        return Evidence(False, f"{text}; {part1}; {scan}, no pair keeps the optimum's V10, "
                               f"Vmax, peak power and end SoC together: the scan decides nothing"
                               f"{note}")
    open_ = pairs[keeps_all & ~witnessed]
    if len(open_):
        u = open_.iloc[0]
        return Evidence(False, (
            f"{text}; {part1}; {scan}, at Cmax = {u.cmax:g} N.m with {u.imax:g} A per cell the "
            f"optimum keeps its numbers but no light design on the grid is inside every "
            f"constraint (best V10 {u.light_v10:.1f} km/h) and none is shown infeasible "
            f"either: undecided{note}"))
    part2 = (f"{scan}, {int((witnessed & keeps_v10).sum())} of the {len(kv)} pairs that keep the "
             f"optimum's V10 (all {int(keeps_all.sum())} that also keep its Vmax, peak power and "
             f"end SoC) leave a light design inside every constraint, the light packs' best V10 "
             f"there being {kv.light_v10.min():.1f}-{kv.light_v10.max():.1f} km/h")
    return Evidence(True, f"{text}; {part1}; {part2}: no value reproduces the floor{note}")


def soc_floor_evidence(front: pd.DataFrame, paper, mass_floor: Evidence) -> Evidence:
    """Does the paper's end-SoC band follow from its mass band? evpipe's front restricted to
    packs at or above the paper's mass floor: if its end SoC lies inside the paper's band, the
    SoC floor is the mass floor's consequence and shares its verdict; otherwise a fail."""
    floor = float(paper.front_battery_mass_kg[0])
    lo_band, hi_band = (float(x) for x in paper.front_soc_end)
    soc = front["max_speed.soc_end"]
    heavy, light = soc[front["battery_mass_kg"] >= floor], soc[front["battery_mass_kg"] < floor]
    below = (f"the {len(light)} designs under {floor:g} kg end at {light.min():.3f}-"
             f"{light.max():.3f}" if len(light) else f"no design is under {floor:g} kg")
    if not len(heavy):
        return Evidence(False, f"evpipe's front has no design at or above {floor:g} kg; {below}")
    lo, hi = float(heavy.min()), float(heavy.max())
    text = (f"restricted to packs >= {floor:g} kg, evpipe's front ends the 250 s test at SoC "
            f"{lo:.3f}-{hi:.3f}; {below}")
    if lo_band <= lo and hi <= hi_band:
        verdict = "not reproducible" if mass_floor.inconsistent else "fail"
        return Evidence(mass_floor.inconsistent, (
            f"{text}: inside {lo_band:g}-{hi_band:g}, so the SoC floor is the mass floor's "
            f"consequence and shares its verdict ({verdict}, see the battery mass over the "
            "front)"))
    return Evidence(False, f"{text}: outside {lo_band:g}-{hi_band:g} even above the mass floor")


def _band(problem: Problem, key: str) -> tuple[float, float]:
    c = next(c for c in problem.constraint_specs if c.key == key)
    return (-np.inf if c.low is None else c.low, np.inf if c.high is None else c.high)


# -- the table ---------------------------------------------------------------------------------

def verdict_table(paper, wide: pd.DataFrame, front: pd.DataFrame, nedc_duration_s: float,
                  evidence: Callable[[str], Evidence]) -> pd.DataFrame:
    """Every checked number. `wide` is indexed by design label; `evidence(name)` is called only
    for numbers evpipe misses (once per name)."""
    d, o = wide.loc["default"], wide.loc["optimum"]
    cached = functools.cache(evidence)

    def lazy(name: str) -> Callable[[], Evidence]:
        return functools.partial(cached, name)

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
        _row("Pareto designs meeting the constraints", "all",
             f"{int(front['feasible'].sum())} of {len(front)}", "-",
             bool(len(front) and front["feasible"].all())),
        inside("battery mass over the front [kg]", paper.front_battery_mass_kg,
               front["battery_mass_kg"], lazy("front|battery_mass_kg")),
        inside("SoC at the end of the 250 s test over the front", paper.front_soc_end,
               front["max_speed.soc_end"], lazy("front|max_speed.soc_end")),
        close("NEDC SoC drop, default", paper.nedc_soc[0] - paper.nedc_soc[1],
              d["nedc.soc_drop"], paper.nedc_soc_tolerance, lazy("soc_drop")),
        close(f"NEDC repeats down to SoC {paper.soc_min:g}, default", paper.nedc_repeats[0],
              (paper.nedc_soc[0] - paper.soc_min) / d["nedc.soc_drop"], paper.nedc_repeats[1],
              lazy("soc_drop"), fmt=".3g"),
        inside("Table 2 peak power P over the front [kW]", paper.table2_peak_power_kw,
               front["max_speed.peak_power_kw"], lazy("power")),
    ]
    for label in ("min_mass", "min_gear"):
        for key, name in (("acceleration.v10_kmh", "V10"), ("acceleration.vmax_kmh", "Vmax")):
            rows.append(_constraint_row(paper, wide.loc[label], label, key, name, lazy))
    rows.append(spans("Table 2 gear ratio range over the front", paper.table2_rg, front["rg"],
                      paper.table2_rg_tolerance, lazy("rg")))
    return pd.DataFrame(rows, columns=COLUMNS)


def printed(value: float) -> float:
    """Half a unit of the last digit the paper prints: "exact" as far as the paper says."""
    text = repr(float(value))
    decimals = len(text.split(".")[1].rstrip("0")) if "." in text else 0
    return 0.5 * 10.0 ** -decimals


def _constraint_row(paper, row: pd.Series, label: str, key: str, name: str,
                    lazy: Callable[[str], Callable[[], Evidence]]) -> dict:
    band = paper.constraint_bands[key]
    value = row[key]
    return _row(f"{label} ({row['ns']:g}s{row['np']:g}p, Emf {row['emf']:g}, Rg {row['rg']:g}) "
                f"{name} inside the constraint [km/h]", f"{band[0]:g}-{band[1]:g} (on the front)",
                f"{value:.4g}", "band", bool(band[0] <= value <= band[1]),
                lazy(f"{label}|{key}"))


def _pv(pair, row: pd.Series, key: str) -> tuple[float, float, float]:
    """(paper value, evpipe value, tolerance) from a [value, tolerance] pair."""
    return float(pair[0]), float(row[key]), float(pair[1])


# -- figures -----------------------------------------------------------------------------------

def _trace(traces: pd.DataFrame, label: str, scenario: str) -> pd.DataFrame:
    return traces[(traces.label == label) & (traces.scenario == scenario)]


def _figure(out: Path, name: str, title: str, draw: Callable) -> str:
    fig = Figure(figsize=(7.0, 3.6), layout="constrained")  # no pyplot: no GUI backend needed
    ax = fig.add_subplot()
    draw(ax)
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8)
    fig.savefig(out / f"{name}.png", dpi=110)
    return f"{name}.png"


def figures(out: Path, traces: pd.DataFrame, front: pd.DataFrame, wide: pd.DataFrame,
            paper) -> list[tuple[str, str]]:
    """The paper's Figs 14-21 redrawn from evpipe's results, the paper's values marked."""
    nedc = _trace(traces, "default", "nedc")
    opt = _trace(traces, "optimum", "max_speed")
    acc = _trace(traces, "optimum", "acceleration")
    red = dict(color="tab:red", ls="--", lw=1)

    def fig14(ax):
        ax.plot(nedc.time_s, nedc.speed_ref_kmh, label="NEDC reference")
        ax.plot(nedc.time_s, nedc.speed_kmh, lw=0.8, label="vehicle (default design)")
        ax.set(xlabel="time [s]", ylabel="speed [km/h]")

    def fig15(ax):
        ax.plot(nedc.time_s, nedc.soc, label="evpipe")
        for soc, text in zip(paper.nedc_soc, ("paper: start", "paper: end"), strict=True):
            ax.axhline(soc, **red, label=f"{text} {soc:g}")
        ax.set(xlabel="time [s]", ylabel="SoC")

    def fig16(ax):
        ax.plot(nedc.time_s, nedc.torque_nm, lw=0.8)
        ax.set(xlabel="time [s]", ylabel="motor torque [N.m]")

    def fig17(ax):
        ax.plot(nedc.time_s, nedc.power_kw, lw=0.8)
        ax.set(xlabel="time [s]", ylabel="battery power [kW]")

    def fig18(ax):
        sc = ax.scatter(front.battery_mass_kg, front["max_speed.peak_power_kw"], c=front.rg,
                        s=14, label="evpipe front")
        ax.figure.colorbar(sc, ax=ax, label="Rg")
        (m0, m1), (p0, p1) = paper.front_battery_mass_kg, paper.table2_peak_power_kw
        ax.add_patch(Rectangle((m0, p0), m1 - m0, p1 - p0, fill=False, ec="tab:red",
                                   ls="--", label="paper: front mass band x Table 2 P"))
        for i, label in enumerate(NAMED):
            xy = (wide.loc[label, "battery_mass_kg"], wide.loc[label, "max_speed.peak_power_kw"])
            ax.plot(*xy, "k^", ms=5)
            ax.annotate(label, xy, xytext=(-20, 8 if i % 2 else -12), textcoords="offset points",
                        fontsize=7)
        ax.set(xlabel="battery mass [kg]", ylabel="peak power, 250 s test [kW]")

    def fig19(ax):
        ax.plot(acc.time_s, acc.speed_kmh, label="acceleration test")
        ax.plot(opt.time_s, opt.speed_kmh, label="250 s max-speed test")
        v10, vmax = paper.optimum.v10_kmh[0], paper.optimum.vmax_kmh[0]
        ax.plot([10.0], [v10], "rx", label=f"paper V10 {v10:g}")
        ax.axhline(vmax, **red, label=f"paper Vmax {vmax:g}")
        ax.set(xlabel="time [s]", ylabel="speed [km/h]")

    def fig20(ax):
        ax.plot(opt.time_s, opt.soc, label="evpipe")
        ax.axhline(paper.optimum.soc_end[0], **red, label=f"paper end {paper.optimum.soc_end[0]:g}")
        ax.set(xlabel="time [s]", ylabel="SoC")

    def fig21(ax):
        ax.plot(opt.time_s, opt.power_kw, label="evpipe")
        ax.axhline(paper.optimum.peak_power_kw[0], **red,
                   label=f"paper peak {paper.optimum.peak_power_kw[0]:g} kW")
        ax.set(xlabel="time [s]", ylabel="battery power [kW]")

    specs = [
        ("fig14", "Fig. 14: NEDC reference and vehicle speed (default design)", fig14),
        ("fig15", "Fig. 15: SoC over NEDC (default design)", fig15),
        ("fig16", "Fig. 16: motor torque over NEDC (default design)", fig16),
        ("fig17", "Fig. 17: electric power over NEDC (default design)", fig17),
        ("fig18", "Fig. 18: Pareto front (evpipe) and Table 2's ranges", fig18),
        ("fig19", "Fig. 19: vehicle speed, optimal configuration", fig19),
        ("fig20", "Fig. 20: SoC, optimal configuration, 250 s test", fig20),
        ("fig21", "Fig. 21: electric power, optimal configuration, 250 s test", fig21),
    ]
    return [(title, _figure(out, name, title, draw)) for name, title, draw in specs]


# -- the command -------------------------------------------------------------------------------

def named_designs(cfg: DictConfig) -> dict[str, dict]:
    designs = OmegaConf.to_container(cfg.reproduction.designs, resolve=True)
    missing = [k for k in NAMED if k not in designs]
    if missing:
        raise ConfigError(f"reproduction.designs: missing {missing}; need {', '.join(NAMED)}")
    return designs


def run_study(cfg: DictConfig, store) -> str:
    """The NSGA-II study's run_id: `reproduction.study_run`, or a new optimize run."""
    given = cfg.reproduction.get("study_run")
    if given:
        if store.run(str(given))["mode"] != "optimize":
            raise ConfigError(f"reproduction.study_run={given}: not an optimize run")
        return str(given)
    from evpipe import optimize

    study = cfg.copy()
    with open_dict(study):
        study.mode = "optimize"
        study.resume = None
    return optimize.main(study, store)


def pareto_front(store, run_id: str) -> pd.DataFrame:
    """The study's Pareto designs, one wide row each (variables, mass, feasibility, metrics)."""
    ids = store.read_sql("SELECT design_id FROM pareto WHERE run_id = :r", {"r": run_id})
    designs = store.designs(run_id)
    designs = designs[designs.design_id.isin(ids.design_id)]
    wide = store.metrics(run_id, wide=True)
    return designs.merge(wide, on="design_id", how="left").reset_index(drop=True)


def main(cfg: DictConfig, store, out_dir: Path | None = None) -> str:
    """Run everything, write the report, return the run_id of the paper-designs run."""
    from evpipe.evaluate import Evaluator

    designs = named_designs(cfg)
    problem = Problem.from_cfg(cfg)
    with recorded_run(store, cfg, mode="simulate") as run_id:
        X = pd.DataFrame(list(designs.values()))
        wide = Evaluator(cfg, store, run_id, problem)(X).set_index(pd.Index(list(designs)))
        traces = evpipe.simulate(cfg, X, traces=True).traces
        for row, design_id in enumerate(wide.design_id):
            store.write_traces(int(design_id), traces[traces.row == row])
        traces = traces.assign(label=np.array(list(designs))[traces.row])
        study_id = run_study(cfg, store)
        front = pareto_front(store, study_id)
        paper = _paper(cfg, problem)
        table = verdict_table(paper, wide, front, cycles.nedc().duration_s,
                              _evidence(cfg, designs, wide, front, problem, paper))
        out = Path(cfg.reproduction.out_root) / run_id
        out.mkdir(parents=True, exist_ok=True)
        figs = figures(out, traces, front, wide, paper)
        write(out, table, figs, run_id, study_id)
    print(tabulate(table.drop(columns="reason"), headers="keys", showindex=False))
    print(f"report: {out / 'report.md'}")
    return run_id


def _paper(cfg: DictConfig, problem: Problem) -> DictConfig:
    """The paper's numbers plus the problem's constraint bands (named-design checks)."""
    paper = cfg.reproduction.paper.copy()
    with open_dict(paper):
        paper.constraint_bands = {k: list(_band(problem, k)) for k in
                                  ("acceleration.v10_kmh", "acceleration.vmax_kmh")}
    return paper


def _evidence(cfg, designs, wide, front, problem, paper) -> Callable[[str], Evidence]:
    @functools.cache
    def mass_floor() -> Evidence:
        pairs = mass_floor_scan(cfg, designs, problem, paper)
        return mass_floor_evidence(pairs, front, problem, paper, float(cfg.cell.current_max_a))

    def compute(name: str) -> Evidence:
        if name == "soc_drop":
            return soc_drop_evidence(cfg, designs["default"], wide.loc["default"], paper)
        if name == "power":
            return power_evidence(cfg, designs["optimum"], front, problem, paper)
        if name == "rg":
            return rg_evidence(cfg, wide.loc["optimum"], problem, paper)
        label, key = name.split("|")
        if name == "front|battery_mass_kg":
            return mass_floor()
        if name == "front|max_speed.soc_end":
            return soc_floor_evidence(front, paper, mass_floor())
        return named_design_evidence(cfg, designs, label, key, problem, paper)

    return compute


def write(out: Path, table: pd.DataFrame, figs: list[tuple[str, str]], run_id: str,
          study_id: str) -> None:
    """verdicts.csv and report.md (the table, the evidence, the figures)."""
    table.to_csv(out / "verdicts.csv", index=False)
    counts = table.verdict.value_counts()
    lines = [f"# Reproduction of the paper: run {run_id}", "",
             f"Paper designs: run `{run_id}`; NSGA-II study: run `{study_id}` (both in the "
             "database). " + ", ".join(f"{counts.get(v, 0)} {v}" for v in VERDICTS) + ".", "",
             table.to_markdown(index=False), ""]
    lines += [f"![{title}]({name})\n" for title, name in figs]
    (out / "report.md").write_text("\n".join(lines))
