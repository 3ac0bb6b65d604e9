"""The DC-AC inverter: P_i = nu P_b (eq. 2) and phase amplitude a Vb / 2 (eq. 6)."""

from dataclasses import dataclass

from numba import njit

from evpipe.components.base import param


@dataclass(frozen=True)
class Inverter:
    """Efficiency in both directions and the bound on the modulation coefficient `a`."""

    efficiency: float = param(0.98, 0.5, 1.0, "", "conversion efficiency nu, both directions")
    modulation_max: float = param(
        6.0, 0.1, 20.0, "", "upper bound of the PID output a (phase amplitude a Vb / 2)"
    )


@njit(cache=True, error_model="numpy", inline="always")
def battery_power_w(motor_power_w, efficiency, inv_efficiency):
    """Battery-side power for a motor-side power: losses both ways (eq. 2 read as nu < 1)."""
    return motor_power_w * (inv_efficiency if motor_power_w >= 0.0 else efficiency)
