"""The pack: Ns series x Np parallel cells, SoC by coulomb counting (eq. 1), Vb = Ns OCV(SoC)."""

import math
from collections import namedtuple
from dataclasses import dataclass

from numba import njit

from evpipe.components.base import param
from evpipe.components.numerics import sqrt


@dataclass(frozen=True)
class Battery:
    """Pack topology and state; `internal_resistance_ohm` = 0 is the paper's ideal source."""

    n_series: int = param(80, 1, 100, "", "cells in series N_s", integer=True)
    n_parallel: int = param(5, 1, 10, "", "parallel strings N_p", integer=True)
    soc_init: float = param(0.8, 0.05, 1.0, "", "initial state of charge SoC_int")
    internal_resistance_ohm: float = param(0.0, 0.0, 0.1, "ohm", "DC resistance of one cell")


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


#: A pack's constants, reciprocals included, built once (`pack_consts`).
PackConsts = namedtuple(
    "PackConsts", "r_pack inv_r_pack inv_2r i_dis_max v_min i_chg_max v_max inv_capacity_as")


@njit(cache=True, error_model="numpy", inline="always")
def pack_consts(n_series, n_parallel, r_cell_ohm, i_cell_max_a, i_cell_chg_a, v_cell_min_v,
                v_cell_max_v, capacity_ah):
    """The `PackConsts` of Ns x Np cells: resistance, current and voltage limits and the
    reciprocal of the charge capacity of the pack."""
    r_pack = n_series * r_cell_ohm / n_parallel
    inv_r = 1.0 / r_pack if r_pack > 0.0 else 0.0
    return PackConsts(r_pack, inv_r, 0.5 * inv_r, n_parallel * i_cell_max_a,
                      n_series * v_cell_min_v, n_parallel * i_cell_chg_a, n_series * v_cell_max_v,
                      1.0 / (capacity_ah * 3600.0 * n_parallel))


@njit(cache=True, error_model="numpy", inline="always")
def discharge_limit_a(pc, voc_v):
    """Largest pack current: the per-cell limit, and the cut-off voltage through the resistance."""
    if pc.r_pack > 0.0:
        return min(pc.i_dis_max, max(voc_v - pc.v_min, 0.0) * pc.inv_r_pack)
    return pc.i_dis_max


@njit(cache=True, error_model="numpy", inline="always")
def charge_limit_a(pc, voc_v):
    """Largest charging current magnitude: per-cell limit and charge cut-off voltage."""
    if pc.r_pack > 0.0:
        return min(pc.i_chg_max, max(pc.v_max - voc_v, 0.0) * pc.inv_r_pack)
    return pc.i_chg_max


@njit(cache=True, error_model="numpy", inline="always")
def current_for_power_a(pc, power_w, voc_v):
    """Pack current delivering terminal power P = (Voc - I R) I; NaN when beyond the battery."""
    if pc.r_pack <= 0.0:
        return power_w / voc_v
    disc = voc_v * voc_v - 4.0 * pc.r_pack * power_w
    if disc < 0.0:
        return math.nan
    return (voc_v - sqrt(disc)) * pc.inv_2r
