"""The permanent-magnet synchronous motor (the paper's Figs 6-10), in two readings.

`pmsm_foc`: quasi-steady dq frame with i_d = 0. Per-phase back-EMF amplitude Emf * wm, torque
1.5 Emf i_q (the three-phase power balance), copper loss 1.5 R i_q^2, viscous loss B wm.
`pmsm_phasor`: the paper's equations in steady-state phasor form. The inverter voltage a Vb / 2 is
in phase with E; the R-(L - M) circuit sets the current; Pe = v . i and C = min(Pmax, Pe) / wm
capped at Cmax, so the electric power equals the shaft power C wm (the paper has no copper loss
in the torque equation).
Both are limited by Cmax, Pmax / wm and the battery current, and give no torque at wmax.
`efficiency_map`: the motor and its power electronics as ADVISOR, Autonomie and FASTSim know
them: an efficiency against shaft power / Pmax, in both directions, with Pmax and optional torque
and speed limits. The electrical power is P_shaft / eta when driving and P_shaft eta when
generating; every loss is the map's (booked as the copper loss; the PMSM circuit, viscous and
voltage fields are not used).
"""

import math
from collections import namedtuple
from dataclasses import dataclass

import numpy as np
from numba import njit

from evpipe.components.base import ConfigError, param
from evpipe.components.numerics import (
    TAB_DRIVE,
    TAB_REGEN,
    TABLE_POINTS,
    TS,
    TV,
    TX,
    constant_table,
    segment_table,
    sqrt,
    table_value,
)

# pmsm_abc: evpipe/sim/abc.py
MOTOR_KINDS = {"pmsm_foc": 0, "pmsm_phasor": 1, "pmsm_abc": 2, "efficiency_map": 3}
KIND_MAP = MOTOR_KINDS["efficiency_map"]
INTERPOLATIONS = ("linear", "previous")
#: Fields an efficiency map does not use (its efficiency holds the circuit's losses).
PMSM_ONLY = ("emf_nm_per_a", "resistance_ohm", "inductance_h", "mutual_inductance_h",
             "pole_pairs", "viscous_nm_s_per_rad", "phase_current_max_a")


@dataclass(frozen=True)
class Motor:
    """Performance limits (Fig. 7) and internal characteristics of the motor."""

    kind: str = "pmsm_foc"
    power_max_w: float = param(100e3, 1e3, 1e6, "W", "mechanical power limit P_max")
    torque_max_nm: float = param(132.0, 1.0, 5000.0, "N.m", "torque limit C_max (null: none, "
                                 "efficiency_map only)", none=math.inf)
    speed_max_rad_s: float = param(726.0, 10.0, 3000.0, "rad/s", "speed limit w_max (null: "
                                   "none, efficiency_map only)", none=math.inf)
    speed_taper_rad_s: float = param(5.0, 0.1, 100.0, "rad/s", "torque falls to 0 over this band")
    emf_nm_per_a: float = param(1.0, 0.1, 2.0, "N.m/A", "EMF constant Emf (E = Emf wm)")
    resistance_ohm: float = param(0.02, 0.0, 10.0, "ohm", "phase resistance R")
    inductance_h: float = param(3e-4, 0.0, 1.0, "H", "phase self-inductance L")
    mutual_inductance_h: float = param(5e-5, 0.0, 1.0, "H", "mutual inductance M")
    pole_pairs: int = param(4, 1, 50, "", "pole pairs p", integer=True)
    inertia_kg_m2: float = param(0.05, 0.0, 10.0, "kg.m2", "rotor inertia J")
    viscous_nm_s_per_rad: float = param(0.012, 0.0, 1.0, "N.m.s/rad", "viscous loss B")
    phase_current_max_a: float = param(600.0, 1.0, 1e4, "A", "phase current amplitude limit")
    #: efficiency_map: shaft power / power_max_w; an axis from 0 is mirrored for regeneration,
    #: one from -1 gives it; it ends at 1.
    efficiency_power_fraction_points: tuple = ()
    efficiency_values: tuple = ()  # efficiency_map: at each point, in (0, 1]
    efficiency_interpolation: str = "linear"  # linear, or previous (FASTSim's Step: Lower)

    def check(self, section: str) -> None:
        """Kind must be known; a PMSM needs finite limits and L - M >= 0, a map a valid table."""
        if self.kind not in MOTOR_KINDS:
            allowed = ", ".join(MOTOR_KINDS)
            raise ConfigError(f"{section}.kind={self.kind!r}: unknown motor; allowed: {allowed}")
        if self.kind == "efficiency_map":
            self._check_map(section)
            return
        if self.efficiency_power_fraction_points or self.efficiency_values:
            raise ConfigError(f"{section}.efficiency_values: only for {section}.kind="
                              f"efficiency_map (this motor is {self.kind})")
        for key in ("torque_max_nm", "speed_max_rad_s"):
            if not math.isfinite(getattr(self, key)):
                raise ConfigError(f"{section}.{key}=null: a PMSM needs this limit; null (none) "
                                  f"is for {section}.kind=efficiency_map")
        if self.mutual_inductance_h > self.inductance_h:
            raise ConfigError(
                f"{section}.mutual_inductance_h={self.mutual_inductance_h:g}: must not exceed "
                f"{section}.inductance_h={self.inductance_h:g} (L - M is the phase inductance)"
            )

    def _check_map(self, section: str) -> None:
        x, eta = list(self.efficiency_power_fraction_points), list(self.efficiency_values)
        key = f"{section}.efficiency_power_fraction_points"
        if self.efficiency_interpolation not in INTERPOLATIONS:
            raise ConfigError(f"{section}.efficiency_interpolation="
                              f"{self.efficiency_interpolation!r}: allowed: linear, previous")
        if len(x) < 2 or len(x) != len(eta):
            raise ConfigError(f"{section}.efficiency_values: needs one efficiency per point of "
                              f"{key} (>= 2 points)")
        if any(b <= a for a, b in zip(x, x[1:], strict=False)) or x[-1] != 1.0 \
                or x[0] not in (-1.0, 0.0) or 0.0 not in x:
            raise ConfigError(f"{key}={x}: must rise strictly from 0 (mirrored for "
                              f"regeneration) or -1 (through 0) to 1")
        if sum(v >= 0.0 for v in x) > TABLE_POINTS or sum(v <= 0.0 for v in x) > TABLE_POINTS:
            raise ConfigError(f"{key}: at most {TABLE_POINTS} points on each side of 0")
        if any(not 0.0 < v <= 1.0 for v in eta):
            raise ConfigError(f"{section}.efficiency_values: every efficiency must be in (0, 1]")

    def map_tables(self) -> np.ndarray:
        """The drive and regeneration efficiency tables (2, 4, TABLE_POINTS) of a map, each
        against the power fraction |P_shaft| / power_max_w on [0, 1]; unit tables otherwise."""
        if self.kind != "efficiency_map":
            return np.stack([constant_table(1.0)] * 2)
        x = np.asarray(self.efficiency_power_fraction_points, float)
        eta = np.asarray(self.efficiency_values, float)
        how = self.efficiency_interpolation
        drive = segment_table(x[x >= 0.0], eta[x >= 0.0], how)
        if x[0] == 0.0:  # mirrored
            return np.stack([drive, drive])
        z, eta_z = -x[x <= 0.0][::-1], eta[x <= 0.0][::-1]
        if how == "previous":  # held from each point towards 0 in x: towards 1 in z
            eta_z = np.append(eta_z[1:], eta_z[-1])
        return np.stack([drive, segment_table(z, eta_z, how)])


#: A design's motor constants, reciprocals included, built once (`motor_consts`) so that the
#: per-step limits below divide only by what changes with speed.
MotorConsts = namedtuple(
    "MotorConsts", "kind pmax cmax wmax inv_band emf r x_per_wm t_iph k inv_2k")


@njit(cache=True, error_model="numpy", inline="always")
def copper_coeff(kind, emf, r):
    """k in P_copper = k T^2 for the dq reading (zero for the phasor reading)."""
    if kind == 0:
        return r / (1.5 * emf * emf)
    return 0.0


@njit(cache=True, error_model="numpy", inline="always")
def motor_consts(kind, pmax, cmax, wmax, band, emf, r, poles, l_net, i_phase_max):
    """The `MotorConsts` of a motor (l_net = L - M, the phase inductance)."""
    k = copper_coeff(kind, emf, r)
    return MotorConsts(kind, pmax, cmax, wmax, 1.0 / band, emf, r, poles * l_net,
                       1.5 * emf * i_phase_max, k, 0.5 / k if k > 0.0 else 0.0)


@njit(cache=True, error_model="numpy", inline="always")
def speed_taper(wm, wmax, inv_band):
    """1 below wmax - band, falling linearly to 0 at wmax: the speed limit as a torque limit."""
    return min(max((wmax - wm) * inv_band, 0.0), 1.0)


@njit(cache=True, error_model="numpy", inline="always")
def _torque_for_power(p_w, wm, inv_wm, k, inv_2k):
    """Largest T >= 0 with T wm + k T^2 <= p_w."""
    if p_w <= 0.0:
        return 0.0
    if k <= 0.0:
        return p_w * inv_wm if wm > 1e-9 else math.inf
    return (-wm + sqrt(wm * wm + 4.0 * k * p_w)) * inv_2k


@njit(cache=True, error_model="numpy", inline="always")
def _voltage_torque_foc(wm, v_avail, emf, r, z2, inv_z2):
    """Torque at which |E + (R + jX) i_q| reaches the available phase amplitude (i_d = 0)."""
    e = emf * wm
    if e >= v_avail:
        return 0.0
    if z2 <= 0.0:
        return math.inf
    i = (-e * r + sqrt(e * e * r * r - z2 * (e * e - v_avail * v_avail))) * inv_z2
    return 1.5 * emf * i


@njit(cache=True, error_model="numpy", inline="always")
def _impedance2(m, wm):
    """|R + jX|^2 at motor speed wm (X = p wm (L - M)) and its reciprocal."""
    x = m.x_per_wm * wm
    z2 = m.r * m.r + x * x
    return z2, 1.0 / z2 if z2 > 0.0 else 0.0


@njit(cache=True, error_model="numpy", inline="always")
def _map_input_fraction(tab, y):
    """Largest shaft power fraction x with x / eta(x) <= y (a drive map; eta = a + s x on each
    segment, x / eta rising): the map's shaft power for an electrical power y P_max."""
    best = 0.0
    for i in range(TABLE_POINTS - 1):
        lo, hi, s = tab[TX, i], tab[TX, i + 1], tab[TS, i]
        den = 1.0 - y * s
        x = hi if den <= 0.0 else min(max(y * (tab[TV, i] - s * lo) / den, lo), hi)
        best = max(best, x if lo <= y * tab[TV, i] else 0.0)
    return best


@njit(cache=True, error_model="numpy", inline="always")
def _map_output_fraction(tab, y):
    """Largest shaft power fraction z with z eta(z) <= y (a regeneration map): the map's shaft
    power that generates y P_max; z solves s z^2 + b z = y on a segment (b = a at z = 0)."""
    best = 0.0
    for i in range(TABLE_POINTS - 1):
        lo, hi, s = tab[TX, i], tab[TX, i + 1], tab[TS, i]
        b = tab[TV, i] - s * lo
        disc = b * b + 4.0 * s * y
        z = hi if disc < 0.0 else min(max(2.0 * y / (b + sqrt(max(disc, 0.0))), lo), hi)
        best = max(best, z if lo * tab[TV, i] <= y else 0.0)
    return best


@njit(cache=True, error_model="numpy", inline="always")
def _map_drive_torque_nm(m, tab, wm, p_elec_max_w):
    """Drive envelope of an efficiency map (drive table tab): Cmax, then the shaft power the map
    gives for the smaller of Pmax and what the battery delivers, over wm; the speed taper."""
    x = min(_map_input_fraction(tab, p_elec_max_w / m.pmax), 1.0)
    t = m.cmax if wm <= 1e-9 else min(m.cmax, x * m.pmax / wm)
    return max(t, 0.0) * speed_taper(wm, m.wmax, m.inv_band)


@njit(cache=True, error_model="numpy", inline="always")
def _map_regen_torque_nm(m, tab, wm, p_elec_chg_max_w):
    """Regeneration envelope of an efficiency map (regeneration table tab): Cmax, and the shaft
    power that generates at most what the battery accepts (and at most Pmax), over wm; none at
    standstill."""
    z = min(_map_output_fraction(tab, p_elec_chg_max_w / m.pmax), 1.0)
    inv_wm = 1.0 / wm if wm > 1e-9 else 0.0
    return max(min(m.cmax, z * m.pmax * inv_wm), 0.0)


@njit(cache=True, error_model="numpy", inline="always")
def drive_torque_max_nm(m, tabs, wm, v_avail, p_elec_max_w, tabled):
    """Electromagnetic torque available for traction at speed wm [N.m, >= 0].

    Cmax, Pmax / wm, the battery power, then the voltage: for `pmsm_foc` the phase current
    limit and |E + Z i| = a Vb / 2; for `pmsm_phasor` Pe = 1.5 Re(V I*) with V = a Vb / 2 in
    phase with E and I = (V - E) / (R + jX). `tabs`: the batch tables (`map_tables` first);
    `tabled`: a compile-time flag, True where an efficiency map may be simulated (its code is
    left out of the kernels' other copies).
    """
    if tabled and m.kind == KIND_MAP:
        return _map_drive_torque_nm(m, tabs[TAB_DRIVE], wm, p_elec_max_w)
    inv_wm = 1.0 / wm if wm > 1e-9 else 0.0
    z2, inv_z2 = _impedance2(m, wm)
    t = m.cmax
    if wm > 1e-9:
        t = min(t, m.pmax * inv_wm)
    t = min(t, _torque_for_power(p_elec_max_w, wm, inv_wm, m.k, m.inv_2k))
    if m.kind == 0:
        t = min(t, m.t_iph, _voltage_torque_foc(wm, v_avail, m.emf, m.r, z2, inv_z2))
    elif wm > 1e-9:
        p_phasor = 1.5 * v_avail * (v_avail - m.emf * wm) * m.r * inv_z2 if z2 > 0.0 else math.inf
        t = min(t, max(p_phasor, 0.0) * inv_wm)
    return max(t, 0.0) * speed_taper(wm, m.wmax, m.inv_band)


@njit(cache=True, error_model="numpy", inline="always")
def past_zero_torque(m, wm, v_avail):
    """Whether motor speed wm is at or past the lowest speed where the drive envelope reaches
    zero: the speed limit, and for the PMSM readings the no-load speed, where the back-EMF
    equals the phase amplitude v_avail (written without a division)."""
    return wm >= m.wmax or (m.kind != KIND_MAP and m.emf * wm >= v_avail)


@njit(cache=True, error_model="numpy", inline="always")
def regen_torque_max_nm(m, tabs, wm, p_elec_chg_max_w, tabled):
    """Magnitude of the braking torque the motor can generate at speed wm [N.m, >= 0].

    The phasor reading can only draw back what a voltage in phase with E allows: at V = E / 2
    it generates 1.5 R E^2 / (4 |Z|^2), the most it can (zero at standstill, rising then falling
    with speed). `tabs`, `tabled` as in `drive_torque_max_nm`.
    """
    if tabled and m.kind == KIND_MAP:
        return _map_regen_torque_nm(m, tabs[TAB_REGEN], wm, p_elec_chg_max_w)
    inv_wm = 1.0 / wm if wm > 1e-9 else 0.0
    t = m.cmax
    if wm > 1e-9:
        t = min(t, m.pmax * inv_wm)
        # Generated power |T| wm - k T^2 must stay within what the battery accepts.
        if m.k > 0.0:
            disc = wm * wm - 4.0 * m.k * p_elec_chg_max_w
            if disc > 0.0:
                t = min(t, (wm - sqrt(disc)) * m.inv_2k)
        else:
            t = min(t, p_elec_chg_max_w * inv_wm)
    if m.kind == 0:
        t = min(t, m.t_iph)
    else:
        z2, inv_z2 = _impedance2(m, wm)
        if z2 > 0.0:
            t = min(t, 0.375 * m.r * m.emf * m.emf * wm * inv_z2)
    return max(t, 0.0)


@njit(cache=True, error_model="numpy", inline="always")
def electrical_power_w(m, tabs, torque_nm, speed_rad_s, tabled):
    """Motor-side electrical power [W]: shaft power plus copper loss k T^2; for an efficiency
    map (`tabs`, `tabled` as in `drive_torque_max_nm`) P_shaft / eta driving, P_shaft eta
    generating."""
    p_shaft = torque_nm * speed_rad_s
    if tabled and m.kind == KIND_MAP:
        x = p_shaft / m.pmax
        if p_shaft >= 0.0:
            return p_shaft / table_value(tabs[TAB_DRIVE], x)
        return p_shaft * table_value(tabs[TAB_REGEN], -x)
    return p_shaft + m.k * torque_nm * torque_nm
