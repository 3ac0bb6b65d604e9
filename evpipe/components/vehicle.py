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


@njit(cache=True, error_model="numpy")
def road_load_n(speed_mps, mass_kg, crr, grade_rad, rho, area_m2, cd, g):
    """Rolling, grade and aerodynamic resistance M g (Crr cos a + sin a) + rho A Cd v^2 / 2 [N]."""
    return (
        mass_kg * g * (crr * math.cos(grade_rad) + math.sin(grade_rad))
        + 0.5 * rho * area_m2 * cd * speed_mps * speed_mps
    )

