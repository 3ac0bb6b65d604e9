"""evpipe's evidence on the paper's numbers it misses, computed by the model.

Each function states whether the paper's number is inconsistent with the paper's other numbers
(then the miss is "not reproducible") and why, from counterfactual scans (`evpipe.paper.scans`)
and the physics of the limits. `ModelWitness` answers the verdict table's questions with them.
"""

from __future__ import annotations

import functools

import numpy as np
import pandas as pd
from omegaconf import DictConfig

from evpipe.paper.facts import PaperFacts, band
from evpipe.paper.scans import (
    CMAX_GRID,
    CONSTRAINT_SCANS,
    IMAX_GRID,
    LIFTED_LIMITS,
    LIGHT_EMF,
    TORQUE_GRID_NM,
    VISCOUS_MAX_NM_S_PER_RAD,
    VISCOUS_STEPS,
    first_crossing,
    interval,
    mass_floor_scan,
    scan,
)
from evpipe.paper.verdicts import Evidence
from evpipe.problem import Problem


class ModelWitness:
    """The verdict table's evidence for one reproduction (each piece computed once, on demand):
    the config, the named designs, their results indexed by label and the study's front."""

    def __init__(self, cfg: DictConfig, designs: dict, wide: pd.DataFrame, front: pd.DataFrame,
                 problem: Problem, paper: PaperFacts):
        self.cfg, self.designs, self.wide, self.front = cfg, designs, wide, front
        self.problem, self.paper = problem, paper

    def soc_drop(self) -> Evidence:
        return soc_drop_evidence(self.cfg, self.designs["default"], self.wide.loc["default"],
                                 self.paper)

    def power(self) -> Evidence:
        return power_evidence(self.cfg, self.designs["optimum"], self.front, self.problem,
                              self.paper)

    def rg(self) -> Evidence:
        return rg_evidence(self.cfg, self.wide.loc["optimum"], self.problem, self.paper)

    @functools.cached_property
    def _mass_floor(self) -> Evidence:
        pairs = mass_floor_scan(self.cfg, self.designs, self.problem, self.paper)
        return mass_floor_evidence(pairs, self.front, self.problem, self.paper,
                                   float(self.cfg.cell.current_max_a))

    def mass_floor(self) -> Evidence:
        return self._mass_floor

    def soc_floor(self) -> Evidence:
        return soc_floor_evidence(self.front, self.paper, self._mass_floor)

    def named(self, label: str, key: str) -> Evidence:
        return named_design_evidence(self.cfg, self.designs, label, key, self.problem,
                                     self.paper)


def soc_drop_evidence(cfg: DictConfig, design: dict, wide: pd.Series,
                      paper: PaperFacts) -> Evidence:
    """Energy a 0.13 NEDC drop takes against the wheel energy; and the viscous loss B it
    would need, with what B does to the 250 s test the paper also reports."""
    drop_paper = paper.nedc_soc[0] - paper.nedc_soc[1]
    pack_wh = (design["ns"] * design["np"] * cfg.cell.capacity_ah * cfg.cell.voltage_nominal_v)
    need_wh = drop_paper * pack_wh
    km = wide["nedc.distance_km"]
    wheel_wh = wide["nedc.wheel_energy_pos_wh_per_km"] * km
    battery_wh = wide["nedc.energy_wh_per_km"] * km
    path = "motor.viscous_nm_s_per_rad"
    grid = np.linspace(cfg.motor.viscous_nm_s_per_rad, VISCOUS_MAX_NM_S_PER_RAD, VISCOUS_STEPS)
    swept = scan(cfg, design, path, grid)
    b = first_crossing(swept, path, "nedc.soc_drop", drop_paper)
    target, tol = paper.default.soc_end
    text = (f"a {drop_paper:.2f} drop of the {pack_wh / 1000:.1f} kWh pack is {need_wh / 1000:.2f} "
            f"kWh ({need_wh / km:.0f} Wh/km) while the wheels take {wheel_wh / 1000:.2f} kWh "
            f"({wheel_wh / km:.0f} Wh/km) over NEDC: a {100 * wheel_wh / need_wh:.0f} % efficient "
            f"drive train (evpipe draws {battery_wh / 1000:.2f} kWh)")
    if b is None:
        return Evidence(True, f"{text}; no viscous loss B <= {VISCOUS_MAX_NM_S_PER_RAD:g} "
                              "N.m.s/rad reaches it")
    soc_250 = float(np.interp(b, swept[path], swept["max_speed.soc_end"]))
    breaks = abs(soc_250 - target) > tol
    return Evidence(breaks, f"{text}; the B that would give it ({b:.3g} N.m.s/rad) ends the 250 s "
                            f"test at SoC {soc_250:.3f}, not the paper's {target:g}")


def power_evidence(cfg: DictConfig, design: dict, front: pd.DataFrame, problem: Problem,
                   paper: PaperFacts) -> Evidence:
    """The front's peak power inside Table 2's other ranges, the battery's maximum power, and
    the torque limit a 151 kW peak would need once every other limit is lifted."""
    lo_kw = paper.table2_peak_power_kw[0]
    cell = cfg.cell
    ns, n_par = paper.table2_ns.high, paper.table2_np.high  # Table 2's biggest pack
    big_pack_kw = ns * n_par * cell.current_max_a * cell.voltage_nominal_v / 1000
    path = "motor.torque_max_nm"
    swept = scan(cfg, design, path, TORQUE_GRID_NM, LIFTED_LIMITS)
    cmax = first_crossing(swept, path, "max_speed.peak_power_kw", lo_kw)
    text = (f"evpipe's front peaks at {front['max_speed.peak_power_kw'].min():.1f}-"
            f"{front['max_speed.peak_power_kw'].max():.1f} kW; at {cell.current_max_a:g} A per "
            f"cell even {ns:g}s{n_par:g}p gives at most {big_pack_kw:.0f} kW")
    if cmax is None:
        return Evidence(True, f"{text}; no torque limit up to {TORQUE_GRID_NM[-1]:g} N.m "
                              f"reaches {lo_kw:g} kW")
    v10 = float(np.interp(cmax, swept[path], swept["acceleration.v10_kmh"]))
    c1 = band(problem, "acceleration.v10_kmh")
    breaks = not c1[0] <= v10 <= c1[1]
    return Evidence(breaks, f"{text}; with the battery, power and current limits lifted, a "
                            f"{lo_kw:g} kW peak needs Cmax = {cmax:.0f} N.m, and then the "
                            f"optimum's V10 is {v10:.0f} km/h (constraint {c1[0]:g}-{c1[1]:g})")


def named_design_evidence(cfg: DictConfig, designs: dict, label: str, key: str,
                          problem: Problem, paper: PaperFacts) -> Evidence:
    """Range of the parameter setting `key` (Cmax for V10, wmax for Vmax) that puts the named
    design inside the constraint, against the range that gives the optimum its paper value."""
    path, grid = CONSTRAINT_SCANS[key]
    metric = key.split(".")[1]
    value, tol = getattr(paper.optimum, metric)
    limits = band(problem, key)
    mine = interval(scan(cfg, designs[label], path, grid), path, key, *limits)
    optimum = interval(scan(cfg, designs["optimum"], path, grid), path, key,
                        value - tol, value + tol)
    overlap = (mine is not None and optimum is not None
               and max(mine[0], optimum[0]) <= min(mine[1], optimum[1]))
    return Evidence(not overlap,
                    f"{path} giving {label} {metric} in {limits[0]:g}-{limits[1]:g}: "
                    f"{_span(mine)}; "
                    f"giving the optimum its {value:g} +- {tol:g}: {_span(optimum)}"
                    + ("" if overlap else " (no common value)"))


def _span(found) -> str:
    return "none" if found is None else f"{found[0]:g}-{found[1]:g}"


def rg_evidence(cfg: DictConfig, wide_optimum: pd.Series, problem: Problem,
                paper: PaperFacts) -> Evidence:
    """If Vmax is the motor speed limit (wmax rw / Rg), both ends of a Rg range cannot meet c2."""
    wmax, rw = cfg.motor.speed_max_rad_s, cfg.transmission.wheel_radius_m
    v_limit = wmax * rw / wide_optimum["rg"] * 3.6
    speed_limited = abs(wide_optimum["acceleration.vmax_kmh"] - v_limit) <= 0.01 * v_limit
    c2 = band(problem, "acceleration.vmax_kmh")
    lo, hi = paper.table2_rg
    ends = [wmax * rw / rg * 3.6 for rg in (lo, hi)]
    ratio = hi / lo
    return Evidence(bool(speed_limited and ratio > c2[1] / c2[0]),
                    f"evpipe's optimum reaches {wide_optimum['acceleration.vmax_kmh']:.1f} km/h "
                    f"against the speed limit's {v_limit:.1f} (Vmax = wmax rw / Rg); with that "
                    f"wmax, Rg {lo:g} and {hi:g} give {ends[0]:.0f} and {ends[1]:.0f} km/h: their "
                    f"ratio {ratio:.2f} exceeds {c2[1]:g}/{c2[0]:g} = {c2[1] / c2[0]:.3f}, "
                    "so no speed limit puts both inside the Vmax constraint")


def mass_floor_evidence(pairs: pd.DataFrame, front: pd.DataFrame, problem: Problem,
                        paper: PaperFacts, current_a: float) -> Evidence:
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
    c1 = band(problem, "acceleration.v10_kmh")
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
    part1 = _at_current(pairs, excluded, keeps_v10, current_a, c1, o)
    witnessed = pairs["light_feasible"] > 0
    kv = pairs[keeps_v10]
    scanned = (f"scanning Cmax {CMAX_GRID[0]:g}-{CMAX_GRID[-1]:g} N.m with the per-cell limit "
               f"{IMAX_GRID[0]:g}-{IMAX_GRID[-1]:g} A")
    if not keeps_all.any():
        return Evidence(False, f"{text}; {part1}; {scanned}, no pair keeps the optimum's V10, "
                               f"Vmax, peak power and end SoC together: the scan decides nothing"
                               f"{note}")
    open_ = pairs[keeps_all & ~witnessed]
    if len(open_):
        u = open_.iloc[0]
        return Evidence(False, (
            f"{text}; {part1}; {scanned}, at Cmax = {u.cmax:g} N.m with {u.imax:g} A per cell the "
            f"optimum keeps its numbers but no light design on the grid is inside every "
            f"constraint (best V10 {u.light_v10:.1f} km/h) and none is shown infeasible "
            f"either: undecided{note}"))
    part2 = (f"{scanned}, {int((witnessed & keeps_v10).sum())} of the {len(kv)} pairs that "
             f"keep the optimum's V10 (all {int(keeps_all.sum())} that also keep its Vmax, peak "
             f"power and end SoC) leave a light design inside every constraint, the light packs' "
             f"best V10 there being {kv.light_v10.min():.1f}-{kv.light_v10.max():.1f} km/h")
    return Evidence(True, f"{text}; {part1}; {part2}: no value reproduces the floor{note}")


def _at_current(pairs: pd.DataFrame, excluded: pd.Series, keeps_v10: pd.Series,
                current_a: float, c1, optimum) -> str:
    """What the Cmax scan at the config's per-cell current limit shows about the light packs."""
    row0 = pairs[pairs.imax == current_a]
    ex0 = row0[excluded.loc[row0.index]]
    if len(ex0):
        e = ex0.loc[ex0.cmax.idxmax()]
        text = (f"scanning Cmax at {current_a:g} A per cell, they fall below {c1[0]:g} km/h only "
                f"for Cmax <= {e.cmax:g} N.m, where the optimum's V10 is {e.v10:.1f} km/h")
    else:
        text = (f"scanning Cmax at {current_a:g} A per cell, no Cmax in {CMAX_GRID[0]:g}-"
                f"{CMAX_GRID[-1]:g} N.m puts them below {c1[0]:g} km/h")
    k0 = row0[keeps_v10.loc[row0.index]]
    if len(k0):
        w = k0.loc[k0.light_v10.idxmin()]
        v10, tol = optimum.v10_kmh
        text += (f"; where the optimum keeps {v10:g} +- {tol:g} (Cmax "
                 f"{k0.cmax.min():g}-{k0.cmax.max():g} N.m) a light pack reaches "
                 f"{k0.light_v10.min():.1f}-{k0.light_v10.max():.1f} km/h ({w.light_pack})")
    return text


def soc_floor_evidence(front: pd.DataFrame, paper: PaperFacts, mass_floor: Evidence) -> Evidence:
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
