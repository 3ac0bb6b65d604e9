"""Gearbox and wheel: motor torque <-> tractive force (the paper's Fig. 11)."""

from dataclasses import dataclass

from numba import njit

from evpipe.components.base import param


@dataclass(frozen=True)
class Transmission:
    """Single-speed reduction R_g with a constant efficiency, and the wheel radius r_w."""

    gear_ratio: float = param(6.0, 1.0, 12.0, "", "gearbox ratio R_g (motor / wheel speed)")
    efficiency: float = param(1.0, 0.5, 1.0, "", "gear efficiency (paper: ideal gear, 1.0)")
    wheel_radius_m: float = param(0.28, 0.1, 1.0, "m", "wheel radius r_w")


@njit(cache=True, error_model="numpy")
def wheel_force_n(shaft_torque_nm, ratio_per_m, efficiency):
    """Tractive force from the shaft torque; losses oppose the power flow in both directions."""
    if shaft_torque_nm >= 0.0:
        return shaft_torque_nm * ratio_per_m * efficiency
    return shaft_torque_nm * ratio_per_m / efficiency


@njit(cache=True, error_model="numpy")
def shaft_torque_nm(force_n, ratio_per_m, efficiency):
    """Inverse of `wheel_force_n`: the shaft torque that delivers a tractive force."""
    if force_n >= 0.0:
        return force_n / (ratio_per_m * efficiency)
    return force_n * efficiency / ratio_per_m
