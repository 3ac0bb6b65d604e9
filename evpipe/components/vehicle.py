"""The car body: mass and road-load coefficients (the paper's Table 1 and Fig. 12)."""

import math
from dataclasses import dataclass

from numba import njit

from evpipe.components.base import param


@dataclass(frozen=True)
class Vehicle:
    """Road-load parameters. Crr and Cd default to the physically consistent reading of Table 1."""

    mass_kg: float = param(1540.0, 100.0, 40000.0, "kg", "vehicle test mass M_v")
    frontal_area_m2: float = param(1.8, 0.1, 20.0, "m2", "frontal area A_front")
    drag_coefficient: float = param(0.2, 0.01, 2.0, "-", "aerodynamic drag coefficient C_d")
    rolling_coefficient: float = param(0.013, 0.0, 0.5, "-", "rolling resistance coefficient C_ro")
    air_density_kg_m3: float = param(1.2, 0.5, 2.0, "kg/m3", "air density rho")
    gravity_mps2: float = param(9.81, 9.0, 10.5, "m/s2", "gravitational acceleration g")
    aux_power_w: float = param(0.0, 0.0, 1e5, "W", "auxiliary load at the battery terminals, "
                               "standstill included")
    wheel_inertia_kg_m2: float = param(0.0, 0.0, 100.0, "kg.m2", "rotational inertia of one "
                                       "wheel")
    wheel_count: int = param(4, 0, 32, "", "wheels (of wheel_inertia_kg_m2 each)", integer=True)
    traction_accel_max_mps2: float = param(
        math.inf, 0.1, 30.0, "m/s2", "grip limit on the acceleration (null: none)",
        none=math.inf)


@njit(cache=True, error_model="numpy", inline="always")
def moving_mass_kg(mass_kg, inertia_kg_m2, ratio_per_m, wheels_kg_m2, wheel_radius_m):
    """Mass the tractive force accelerates: the car, the rotor's inertia seen at the wheel
    (ratio_per_m = R_g / r_w) and the wheels' inertia wheels_kg_m2 / r_w^2."""
    return (mass_kg + inertia_kg_m2 * ratio_per_m * ratio_per_m
            + wheels_kg_m2 / (wheel_radius_m * wheel_radius_m))


@njit(cache=True, error_model="numpy", inline="always")
def rolling_load_n(mass_kg, crr, grade_rad, g):
    """Rolling resistance M g Crr cos a [N]."""
    return mass_kg * g * crr * math.cos(grade_rad)


@njit(cache=True, error_model="numpy", inline="always")
def grade_load_n(mass_kg, grade_rad, g):
    """Grade resistance M g sin a [N]."""
    return mass_kg * g * math.sin(grade_rad)


@njit(cache=True, error_model="numpy", inline="always")
def static_load_n(mass_kg, crr, grade_rad, g):
    """The speed-independent road load M g (Crr cos a + sin a) [N]."""
    return mass_kg * g * (crr * math.cos(grade_rad) + math.sin(grade_rad))


@njit(cache=True, error_model="numpy", inline="always")
def aero_coeff_kg_m(rho, area_m2, cd):
    """rho A Cd / 2: aerodynamic drag per speed squared [N s2/m2]."""
    return 0.5 * rho * area_m2 * cd


@njit(cache=True, error_model="numpy", inline="always")
def road_load_n(speed_mps, static_n, aero_kg_m):
    """Rolling, grade and aerodynamic resistance M g (Crr cos a + sin a) + rho A Cd v^2 / 2 [N],
    from its static part (`static_load_n`) and aerodynamic coefficient (`aero_coeff_kg_m`)."""
    return static_n + aero_kg_m * speed_mps * speed_mps


@njit(cache=True, error_model="numpy", inline="always")
def traction_force_max_n(m_eff_kg, accel_max_mps2, road_load_n):
    """Largest tractive force the tyres transmit: the one that accelerates the car at the grip
    limit against the road load (FASTSim's v1 <= v0 + a_max dt) [N]; infinite without a limit."""
    return m_eff_kg * accel_max_mps2 + road_load_n


@njit(cache=True, error_model="numpy", inline="always")
def speed_after_mps(speed_mps, dt_s, force_n, inv_mass_kg):
    """Speed after dt under a net force (explicit Euler); brakes and static friction hold the car
    at standstill instead of reversing it. NaN stays NaN (the failure check sees it)."""
    v_new = speed_mps + dt_s * force_n * inv_mass_kg
    return 0.0 if v_new < 0.0 else v_new


@njit(cache=True, error_model="numpy", inline="always")
def kinetic_energy_j(mass_kg, speed_mps):
    """Kinetic energy of the moving mass [J]."""
    return 0.5 * mass_kg * speed_mps * speed_mps
