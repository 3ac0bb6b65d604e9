"""Counterfactual scans: the paper's designs simulated with one parameter swept over a grid.

Each scan is one `evpipe.simulate` batch. The evidence (`evpipe.paper.evidence`) reads from them
which parameter value would give the paper's number and what that value does to the paper's
other numbers.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from omegaconf import DictConfig, open_dict

import evpipe
from evpipe.paper.facts import PaperFacts, band
from evpipe.problem import Problem

#: the grids of the mass-floor scan
CMAX_GRID = np.arange(80.0, 302.0, 2.0)     # motor.torque_max_nm, N.m
IMAX_GRID = np.arange(20.0, 102.0, 2.0)     # cell.current_max_a (and charge), A per cell
LIGHT_EMF = (0.25, 0.5, 1.0, 1.5)           # N.m/A
LIGHT_VMAX_MARGIN = (1.005, 1.01, 1.02, 1.04)  # Rg = wmax rw / (margin x c2's lower bound)
#: the settings of the other scans
VISCOUS_MAX_NM_S_PER_RAD = 1.0  # the NEDC SoC-drop scan runs the viscous loss B up to this
VISCOUS_STEPS = 201
TORQUE_GRID_NM = np.linspace(50.0, 1500.0, 291)  # the peak-power scan, other limits lifted
LIFTED_LIMITS = {"cell.current_max_a": 2000.0, "motor.power_max_w": 1e6,
                 "motor.phase_current_max_a": 1e4}
#: the named-design scans: constrained key -> (the parameter setting it, its grid)
CONSTRAINT_SCANS = {
    "acceleration.v10_kmh": ("motor.torque_max_nm", np.arange(40.0, 400.5, 0.5)),
    "acceleration.vmax_kmh": ("motor.speed_max_rad_s", np.arange(300.0, 1500.5, 1.0)),
}


def simulate_wide(cfg: DictConfig, X: pd.DataFrame) -> pd.DataFrame:
    """`X` with its status and its metrics as `<scenario>.<metric>` columns (one batch; failed
    designs NaN)."""
    res = evpipe.simulate(cfg, X)
    return pd.concat([X.reset_index(drop=True), res.designs[["status"]], res.table()], axis=1)


def scan(cfg: DictConfig, design: dict, path: str, grid: np.ndarray,
         fixed: dict | None = None) -> pd.DataFrame:
    """One design (with `fixed` settings) simulated with `path` set to each grid value."""
    return simulate_wide(cfg, pd.DataFrame([{**design, **(fixed or {}), path: float(g)}
                                            for g in grid]))


def interval(scan: pd.DataFrame, path: str, key: str, lo: float, hi: float):
    """Smallest and largest grid value whose `key` lies in [lo, hi] (None if none does)."""
    hit = scan[(scan[key] >= lo) & (scan[key] <= hi)]
    return (float(hit[path].min()), float(hit[path].max())) if len(hit) else None


def first_crossing(scan: pd.DataFrame, path: str, key: str, level: float):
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


def performance_only(cfg: DictConfig, names: tuple[str, ...]) -> DictConfig:
    """`cfg` running only the named performance tests (no driving cycle): the scans below need
    V10, Vmax and the 250 s test, not NEDC."""
    out = cfg.copy()
    with open_dict(out):
        out.scenario = {}
        out.performance = {k: v for k, v in cfg.performance.items() if k in names}
    return out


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


def mass_floor_scan(cfg: DictConfig, designs: dict, problem: Problem,
                    paper: PaperFacts) -> pd.DataFrame:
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
    c2 = band(problem, "acceleration.vmax_kmh")
    var = {v.name: v for v in problem.variables}
    imax0 = float(cfg.cell.current_max_a)
    opt_cfg = performance_only(cfg, ("acceleration", "max_speed"))
    grid = [(c, i) for i in IMAX_GRID for c in CMAX_GRID]
    grid += [(c, imax0) for c in CMAX_GRID if imax0 not in IMAX_GRID]
    X = pd.DataFrame([{**designs["optimum"], "motor.torque_max_nm": c, "cell.current_max_a": i,
                       "cell.charge_current_max_a": i} for c, i in grid])
    o = simulate_wide(opt_cfg, X)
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
    w = simulate_wide(performance_only(cfg, ("acceleration",)), L.drop(columns="pair")).assign(
        pair=L["pair"])
    c1 = band(problem, "acceleration.v10_kmh")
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
