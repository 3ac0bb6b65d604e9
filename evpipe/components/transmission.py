"""Gearbox and wheel: motor torque <-> tractive force (the paper's Fig. 11)."""

from collections import namedtuple
from dataclasses import dataclass

from numba import njit

from evpipe.components.base import param


@dataclass(frozen=True)
class Transmission:
    """Single-speed reduction R_g with a constant efficiency, and the wheel radius r_w."""

    gear_ratio: float = param(6.0, 1.0, 12.0, "", "gearbox ratio R_g (motor / wheel speed)")
    efficiency: float = param(1.0, 0.5, 1.0, "", "gear efficiency (paper: ideal gear, 1.0)")
    wheel_radius_m: float = param(0.28, 0.1, 1.0, "m", "wheel radius r_w")


#: A gear's ratio per metre k_g = R_g / r_w and its products with the efficiency, built once
#: (`gear_consts`) so that the per-step split multiplies only.
GearConsts = namedtuple("GearConsts", "k_g kge kg_per_eta inv_kge eta_per_kg")


@njit(cache=True, error_model="numpy", inline="always")
def gear_consts(gear_ratio, wheel_radius_m, efficiency):
    """The `GearConsts` of a transmission."""
    k_g = gear_ratio / wheel_radius_m
    return GearConsts(k_g, k_g * efficiency, k_g / efficiency, 1.0 / (k_g * efficiency),
                      efficiency / k_g)


@njit(cache=True, error_model="numpy", inline="always")
def wheel_force_n(gc, shaft_torque_nm):
    """Tractive force from the shaft torque; losses oppose the power flow in both directions."""
    return shaft_torque_nm * (gc.kge if shaft_torque_nm >= 0.0 else gc.kg_per_eta)


@njit(cache=True, error_model="numpy", inline="always")
def shaft_torque_nm(gc, force_n):
    """Inverse of `wheel_force_n`: the shaft torque that delivers a tractive force."""
    return force_n * (gc.inv_kge if force_n >= 0.0 else gc.eta_per_kg)
