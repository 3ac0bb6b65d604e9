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
from dataclasses import dataclass

from numba import njit

from evpipe.components.base import ConfigError, param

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


@njit(cache=True, error_model="numpy")
def speed_taper(wm, wmax, band):
    """1 below wmax - band, falling linearly to 0 at wmax: the speed limit as a torque limit."""
    return min(max((wmax - wm) / band, 0.0), 1.0)


@njit(cache=True, error_model="numpy")
def copper_coeff(kind, emf, r):
    """k in P_copper = k T^2 for the dq reading (zero for the phasor reading)."""
    if kind == 0:
        return r / (1.5 * emf * emf)
    return 0.0


@njit(cache=True, error_model="numpy")
def electric_power_w(kind, torque_nm, wm, emf, r):
    """Motor terminal power for an electromagnetic torque at a speed."""
    return torque_nm * wm + copper_coeff(kind, emf, r) * torque_nm * torque_nm


@njit(cache=True, error_model="numpy")
def _torque_for_power(p_w, wm, k):
    """Largest T >= 0 with T wm + k T^2 <= p_w."""
    if p_w <= 0.0:
        return 0.0
    if k <= 0.0:
        return p_w / wm if wm > 1e-9 else math.inf
    return (-wm + math.sqrt(wm * wm + 4.0 * k * p_w)) / (2.0 * k)


@njit(cache=True, error_model="numpy")
def _voltage_torque_foc(wm, v_avail, emf, r, x):
    """Torque at which |E + (R + jX) i_q| reaches the available phase amplitude (i_d = 0)."""
    e = emf * wm
    if e >= v_avail:
        return 0.0
    z2 = r * r + x * x
    if z2 <= 0.0:
        return math.inf
    i = (-e * r + math.sqrt(e * e * r * r - z2 * (e * e - v_avail * v_avail))) / z2
    return 1.5 * emf * i


@njit(cache=True, error_model="numpy")
def _phasor_power_w(wm, v_avail, emf, r, x):
    """Pe = 1.5 Re(V I*) with V = v_avail in phase with E and I = (V - E) / (R + jX)."""
    z2 = r * r + x * x
    if z2 <= 0.0:
        return math.inf
    return 1.5 * v_avail * (v_avail - emf * wm) * r / z2


@njit(cache=True, error_model="numpy")
def drive_torque_max_nm(kind, wm, v_avail, p_elec_max_w, pmax, cmax, wmax, band, emf, r, x,
                        i_phase_max):
    """Electromagnetic torque available for traction at speed wm [N.m, >= 0]."""
    t = cmax
    if wm > 1e-9:
        t = min(t, pmax / wm)
    k = copper_coeff(kind, emf, r)
    t = min(t, _torque_for_power(p_elec_max_w, wm, k))
    if kind == 0:
        t = min(t, 1.5 * emf * i_phase_max, _voltage_torque_foc(wm, v_avail, emf, r, x))
    elif wm > 1e-9:
        t = min(t, max(_phasor_power_w(wm, v_avail, emf, r, x), 0.0) / wm)
    return max(t, 0.0) * speed_taper(wm, wmax, band)


@njit(cache=True, error_model="numpy")
def regen_torque_max_nm(kind, wm, p_elec_chg_max_w, pmax, cmax, emf, r, x, i_phase_max):
    """Magnitude of the braking torque the motor can generate at speed wm [N.m, >= 0].

    The phasor reading can only draw back what a voltage in phase with E allows: at V = E / 2
    it generates 1.5 R E^2 / (4 |Z|^2), the most it can (zero at standstill, rising then falling
    with speed).
    """
    t = cmax
    if wm > 1e-9:
        t = min(t, pmax / wm)
    k = copper_coeff(kind, emf, r)
    # Generated power |T| wm - k T^2 must stay within what the battery accepts.
    if wm > 1e-9:
        if k > 0.0:
            disc = wm * wm - 4.0 * k * p_elec_chg_max_w
            if disc > 0.0:
                t = min(t, (wm - math.sqrt(disc)) / (2.0 * k))
        else:
            t = min(t, p_elec_chg_max_w / wm)
    if kind == 0:
        t = min(t, 1.5 * emf * i_phase_max)
    else:
        z2 = r * r + x * x
        if z2 > 0.0:
            t = min(t, 1.5 * r * emf * emf * wm / (4.0 * z2))
    return max(t, 0.0)
