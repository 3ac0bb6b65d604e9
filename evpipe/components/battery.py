"""The battery, in two kinds.

`cells` (the paper's): Ns series x Np parallel cells, SoC by coulomb counting (eq. 1),
Vb = Ns OCV(SoC), an optional internal resistance. `energy` (FASTSim's ReversibleEnergyStorage):
an energy store with a capacity, terminal power limits and a one-way efficiency, constant or
against the C-rate (P_terminal [W] / capacity [Wh], + discharging): the chemical power is
P_terminal / eta discharging and P_terminal eta charging. It is simulated as a string of 1 V
cells, as many as its nominal voltage, with no resistance (`energy_store_pack`), which makes the
current the chemical power over that voltage and leaves every energy figure independent of it.
Both kinds count as depleted at `soc_min` and accept no charge from `soc_max` on.
"""

import math
from collections import namedtuple
from dataclasses import dataclass

import numpy as np
from numba import njit

from evpipe.components.base import ConfigError, param
from evpipe.components.numerics import TABLE_POINTS, constant_table, segment_table, sqrt

BATTERY_KINDS = ("cells", "energy")


@dataclass(frozen=True)
class Battery:
    """Pack topology and state; `internal_resistance_ohm` = 0 is the paper's ideal source."""

    kind: str = "cells"
    n_series: int = param(80, 1, 100, "", "cells in series N_s", integer=True)
    n_parallel: int = param(5, 1, 10, "", "parallel strings N_p", integer=True)
    soc_init: float = param(0.8, 0.05, 1.0, "", "initial state of charge SoC_int")
    internal_resistance_ohm: float = param(0.0, 0.0, 0.1, "ohm", "DC resistance of one cell")
    soc_min: float = param(0.0, 0.0, 0.5, "", "state of charge at which it is depleted")
    soc_max: float = param(1.0, 0.5, 1.0, "", "state of charge from which it takes no charge")
    energy_capacity_kwh: float = param(50.0, 1.0, 1000.0, "kWh",
                                       "energy: capacity between SoC 0 and 1")
    power_discharge_max_w: float = param(1e6, 1e3, 1e7, "W",
                                         "energy: discharge power limit at the terminals")
    power_charge_max_w: float = param(1e6, 1e3, 1e7, "W",
                                      "energy: charge power limit at the terminals")
    efficiency: float = param(1.0, 0.5, 1.0, "", "energy: one-way efficiency, both directions "
                              "(null: efficiency_table)", none=1.0)
    specific_energy_wh_per_kg: float = param(
        150.0, 10.0, 1000.0, "Wh/kg", "energy: pack mass = capacity / this, added to the "
        "vehicle mass (null: included in vehicle.mass_kg)", none=math.inf)
    voltage_nominal_v: float = param(360.0, 1.0, 2000.0, "V",
                                     "energy: nominal voltage (scales current_a only)")
    efficiency_c_rate_points_per_h: tuple = ()  # energy: C-rate axis of efficiency_table
    efficiency_soc_points: tuple = ()  # energy: a SoC axis (2-D tables are not simulated)
    efficiency_table: tuple = ()  # energy: efficiency at each C-rate point, in (0, 1]

    def check(self, section: str) -> None:
        """Kind known; an efficiency table only for an energy store, 1-D, rising, in (0, 1]."""
        if self.kind not in BATTERY_KINDS:
            raise ConfigError(f"{section}.kind={self.kind!r}: unknown battery; allowed: "
                              f"{', '.join(BATTERY_KINDS)}")
        if not self.soc_min < self.soc_init <= self.soc_max:
            raise ConfigError(f"{section}.soc_init={self.soc_init:g}: must lie in (soc_min, "
                              f"soc_max] = ({self.soc_min:g}, {self.soc_max:g}]")
        if self.kind == "cells" and self.efficiency != 1.0:
            raise ConfigError(f"{section}.efficiency={self.efficiency:g}: only for {section}."
                              f"kind=energy (a cell pack's loss is its internal resistance)")
        if not self.efficiency_table:
            return
        if self.kind != "energy":
            raise ConfigError(f"{section}.efficiency_table: only for {section}.kind=energy")
        if self.efficiency_soc_points:
            raise ConfigError(f"{section}.efficiency_soc_points: a SoC-dependent efficiency "
                              f"table is not simulated; give a C-rate table or efficiency")
        c, eta = list(self.efficiency_c_rate_points_per_h), list(self.efficiency_table)
        if len(c) < 2 or len(c) != len(eta) or len(c) > TABLE_POINTS:
            raise ConfigError(f"{section}.efficiency_table: needs one value per point of "
                              f"efficiency_c_rate_points_per_h (2 to {TABLE_POINTS} points)")
        if any(b <= a for a, b in zip(c, c[1:], strict=False)):
            raise ConfigError(f"{section}.efficiency_c_rate_points_per_h={c}: must rise strictly")
        if any(not 0.0 < v <= 1.0 for v in eta):
            raise ConfigError(f"{section}.efficiency_table: every efficiency must be in (0, 1]")
        if self.efficiency != 1.0:
            raise ConfigError(f"{section}.efficiency={self.efficiency:g}: give either it or "
                              f"efficiency_table (set efficiency: null)")

    def efficiency_curve(self) -> np.ndarray:
        """The efficiency factor against C-rate as a `segment_table` (1 without a table); the
        efficiency is `efficiency` times it."""
        if not self.efficiency_table:
            return constant_table(1.0)
        return segment_table(self.efficiency_c_rate_points_per_h, self.efficiency_table,
                             "linear")


@njit(cache=True, error_model="numpy")
def ocv_slopes(soc_points, ocv_v):
    """Slope of each segment of the cell's OCV table [V per unit SoC] (computed once per batch)."""
    return (ocv_v[1:] - ocv_v[:-1]) / (soc_points[1:] - soc_points[:-1])


@njit(cache=True, error_model="numpy")
def ocv_segment(soc, soc_points, j):
    """Index of the table segment holding soc, hunted from a previous index j.

    SoC moves by tiny amounts per step, so the hunt is O(1), unlike a search per call.
    """
    last = soc_points.shape[0] - 2
    while j > 0 and soc < soc_points[j]:
        j -= 1
    while j < last and soc >= soc_points[j + 1]:
        j += 1
    return j


@njit(cache=True, error_model="numpy")
def open_circuit_v(soc, n_series, soc_points, ocv_v, slopes, j):
    """Pack open-circuit voltage [V]: np.interp of the cell table on segment j (clamped ends)."""
    if soc <= soc_points[0]:
        return n_series * ocv_v[0]
    if soc >= soc_points[-1]:
        return n_series * ocv_v[-1]
    return segment_ocv_v(soc, n_series, slopes[j], soc_points[j], ocv_v[j])


@njit(cache=True, error_model="numpy", inline="always")
def segment_ocv_v(soc, n_series, slope, soc_start, ocv_start):
    """Pack open-circuit voltage on one linear segment of the cell table [V]."""
    return n_series * (slope * (soc - soc_start) + ocv_start)


@njit(cache=True, error_model="numpy", inline="always")
def soc_after(soc, current_a, dt_s, inv_capacity_as):
    """State of charge after drawing current_a for dt_s (coulomb counting, eq. 1)."""
    return soc - current_a * dt_s * inv_capacity_as


#: Fields each kind does not use (a design may not vary them).
UNUSED = {
    "cells": ("energy_capacity_kwh", "power_discharge_max_w", "power_charge_max_w",
              "efficiency", "specific_energy_wh_per_kg", "voltage_nominal_v"),
    "energy": ("n_series", "n_parallel", "internal_resistance_ohm"),
}


def energy_store_pack(capacity_kwh, voltage_v, p_discharge_w, p_charge_w, specific_wh_per_kg):
    """An energy store as the pack equations simulate it: `voltage_v` cells of 1 V in series
    (OCV = voltage_v, no resistance), one string. Returns the cell's capacity_ah, current_max_a,
    charge_current_max_a and mass_kg, and the pack mass (0 with an infinite specific energy);
    arrays or numbers."""
    pack_kg = capacity_kwh * 1000.0 / specific_wh_per_kg
    return (capacity_kwh * 1000.0 / voltage_v, p_discharge_w / voltage_v,
            p_charge_w / voltage_v, pack_kg / voltage_v, pack_kg)


#: A pack's constants, reciprocals included, built once (`pack_consts`).
PackConsts = namedtuple(
    "PackConsts", "r_pack inv_r_pack inv_2r i_dis_max v_min i_chg_max v_max inv_capacity_as "
    "soc_min soc_max eta inv_eta inv_energy_wh")


@njit(cache=True, error_model="numpy", inline="always")
def pack_consts(n_series, n_parallel, r_cell_ohm, i_cell_max_a, i_cell_chg_a, v_cell_min_v,
                v_cell_max_v, capacity_ah, soc_min, soc_max, eta, v_nominal):
    """The `PackConsts` of Ns x Np cells: resistance, current and voltage limits, the
    reciprocal of the charge capacity of the pack, its SoC window, its one-way efficiency and the
    reciprocal of its energy capacity at v_nominal [1/Wh] (the C-rate's denominator)."""
    r_pack = n_series * r_cell_ohm / n_parallel
    inv_r = 1.0 / r_pack if r_pack > 0.0 else 0.0
    return PackConsts(r_pack, inv_r, 0.5 * inv_r, n_parallel * i_cell_max_a,
                      n_series * v_cell_min_v, n_parallel * i_cell_chg_a, n_series * v_cell_max_v,
                      1.0 / (capacity_ah * 3600.0 * n_parallel), soc_min, soc_max, eta,
                      1.0 / eta, 1.0 / (capacity_ah * n_parallel * v_nominal))


@njit(cache=True, error_model="numpy", inline="always")
def discharge_limit_a(pc, voc_v):
    """Largest pack current: the per-cell limit, and the cut-off voltage through the resistance."""
    if pc.r_pack > 0.0:
        return min(pc.i_dis_max, max(voc_v - pc.v_min, 0.0) * pc.inv_r_pack)
    return pc.i_dis_max


@njit(cache=True, error_model="numpy", inline="always")
def power_max_w(pc, voc_v):
    """Largest terminal power the pack delivers at OCV voc_v: (Voc - I R) I at its discharge
    limit (`discharge_limit_a`) [W]."""
    i_dis = discharge_limit_a(pc, voc_v)
    return (voc_v - i_dis * pc.r_pack) * i_dis


@njit(cache=True, error_model="numpy", inline="always")
def charge_limit_a(pc, voc_v, soc):
    """Largest charging current magnitude: per-cell limit and charge cut-off voltage; none from
    soc_max on."""
    i = pc.i_chg_max
    if pc.r_pack > 0.0:
        i = min(i, max(pc.v_max - voc_v, 0.0) * pc.inv_r_pack)
    return i if soc < pc.soc_max else 0.0


@njit(cache=True, error_model="numpy", inline="always")
def current_for_power_a(pc, power_w, voc_v, eta, inv_eta):
    """Pack current delivering terminal power P = (Voc - I R) I; NaN when beyond the battery.

    Without resistance, a one-way efficiency eta (1 for cells; inv_eta = 1 / eta) turns the
    terminal power into the chemical power Voc I: P / eta discharging, P eta charging.
    """
    if pc.r_pack <= 0.0:
        return power_w * (inv_eta if power_w >= 0.0 else eta) / voc_v
    disc = voc_v * voc_v - 4.0 * pc.r_pack * power_w
    if disc < 0.0:
        return math.nan
    return (voc_v - sqrt(disc)) * pc.inv_2r
