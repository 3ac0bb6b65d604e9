"""The permanent-magnet synchronous motor (the paper's Figs 6-10), in two readings.

`pmsm_foc`: quasi-steady dq frame with i_d = 0. Per-phase back-EMF amplitude Emf * wm, torque
1.5 Emf i_q (the three-phase power balance), copper loss 1.5 R i_q^2, viscous loss B wm.
`pmsm_phasor`: the paper's equations in steady-state phasor form. The inverter voltage a Vb / 2 is
in phase with E; the R-(L - M) circuit sets the current; Pe = v . i and C = min(Pmax, Pe) / wm
capped at Cmax, so the electric power equals the shaft power C wm (the paper has no copper loss
in the torque equation).
Both are limited by Cmax, Pmax / wm and the battery current, and give no torque at wmax.
"""

import math
from collections import namedtuple
from dataclasses import dataclass

from numba import njit

from evpipe.components.base import ConfigError, param
from evpipe.components.numerics import sqrt

MOTOR_KINDS = {"pmsm_foc": 0, "pmsm_phasor": 1, "pmsm_abc": 2}  # pmsm_abc: evpipe/sim/abc.py


@dataclass(frozen=True)
class Motor:
    """Performance limits (Fig. 7) and internal characteristics of the motor."""

    kind: str = "pmsm_foc"
    power_max_w: float = param(100e3, 1e3, 1e6, "W", "mechanical power limit P_max")
    torque_max_nm: float = param(132.0, 1.0, 5000.0, "N.m", "torque limit C_max")
    speed_max_rad_s: float = param(726.0, 10.0, 3000.0, "rad/s", "speed limit w_max")
    speed_taper_rad_s: float = param(5.0, 0.1, 100.0, "rad/s", "torque falls to 0 over this band")
    emf_nm_per_a: float = param(1.0, 0.1, 2.0, "N.m/A", "EMF constant Emf (E = Emf wm)")
    resistance_ohm: float = param(0.02, 0.0, 10.0, "ohm", "phase resistance R")
    inductance_h: float = param(3e-4, 0.0, 1.0, "H", "phase self-inductance L")
    mutual_inductance_h: float = param(5e-5, 0.0, 1.0, "H", "mutual inductance M")
    pole_pairs: int = param(4, 1, 50, "", "pole pairs p", integer=True)
    inertia_kg_m2: float = param(0.05, 0.0, 10.0, "kg.m2", "rotor inertia J")
    viscous_nm_s_per_rad: float = param(0.012, 0.0, 1.0, "N.m.s/rad", "viscous loss B")
    phase_current_max_a: float = param(600.0, 1.0, 1e4, "A", "phase current amplitude limit")

    def check(self, section: str) -> None:
        """Kind must be known and the effective inductance L - M must not be negative."""
        if self.kind not in MOTOR_KINDS:
            allowed = ", ".join(MOTOR_KINDS)
            raise ConfigError(f"{section}.kind={self.kind!r}: unknown motor; allowed: {allowed}")
        if self.mutual_inductance_h > self.inductance_h:
            raise ConfigError(
                f"{section}.mutual_inductance_h={self.mutual_inductance_h:g}: must not exceed "
                f"{section}.inductance_h={self.inductance_h:g} (L - M is the phase inductance)"
            )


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
def drive_torque_max_nm(m, wm, v_avail, p_elec_max_w):
    """Electromagnetic torque available for traction at speed wm [N.m, >= 0].

    Cmax, Pmax / wm, the battery power, then the voltage: for `pmsm_foc` the phase current
    limit and |E + Z i| = a Vb / 2; for `pmsm_phasor` Pe = 1.5 Re(V I*) with V = a Vb / 2 in
    phase with E and I = (V - E) / (R + jX).
    """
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
def regen_torque_max_nm(m, wm, p_elec_chg_max_w):
    """Magnitude of the braking torque the motor can generate at speed wm [N.m, >= 0].

    The phasor reading can only draw back what a voltage in phase with E allows: at V = E / 2
    it generates 1.5 R E^2 / (4 |Z|^2), the most it can (zero at standstill, rising then falling
    with speed).
    """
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
def electrical_power_w(m, torque_nm, speed_rad_s):
    """Motor-side electrical power: shaft power plus copper loss k T^2 [W]."""
    return torque_nm * speed_rad_s + m.k * torque_nm * torque_nm
