"""The speed controller (the paper's PID_Voltage) and the braking split."""

import math
from dataclasses import dataclass

from numba import njit

from evpipe.components.base import param


@dataclass(frozen=True)
class Controller:
    """PID on the speed error; its output is an acceleration demand scaled by the moving mass.

    Positive demand is met by the motor up to its envelope; negative demand is met by
    regeneration up to the motor and battery limits and the rest by friction brakes.
    The integrator stops while the output saturates (conditional integration, anti-windup).
    """

    kp_per_s: float = param(3.0, 0.0, 100.0, "1/s", "proportional gain (m/s2 per m/s)")
    ki_per_s2: float = param(2.0, 0.0, 100.0, "1/s2", "integral gain (m/s2 per m)")
    kd: float = param(0.0, 0.0, 10.0, "", "derivative gain (m/s2 per m/s2)")
    brake_decel_max_mps2: float = param(6.0, 0.5, 12.0, "m/s2", "largest braking demand")
    regen_min_speed_mps: float = param(
        1.0, 0.0, 10.0, "m/s", "below this speed regeneration fades out linearly to zero"
    )


@njit(cache=True, error_model="numpy", inline="always")
def demand_mps2(kp, ki, kd, brake_max, err, integ, e_prev, inv_dt):
    """Acceleration demand: PID on the speed error err (integral integ, previous error e_prev),
    floored at the largest braking demand."""
    d_term = kd * (err - e_prev) * inv_dt if kd != 0.0 else 0.0 * (err - e_prev)
    return max(kp * err + ki * integ + d_term, -brake_max)


@njit(cache=True, error_model="numpy", inline="always")
def braking_saturated(a_cmd, brake_max, err):
    """The demand sits at the braking floor while the car is too fast."""
    return a_cmd <= -brake_max and err < 0.0


@njit(cache=True, error_model="numpy", inline="always")
def drive_saturated(t_req, t_drive, err):
    """The torque demand exceeds the drive envelope while the car is too slow."""
    return t_req > t_drive and err > 0.0


@njit(cache=True, error_model="numpy", inline="always")
def integrated(integ, err, dt, saturated):
    """The integral after a step: frozen while the output saturates (anti-windup)."""
    return integ if saturated else integ + err * dt


@njit(cache=True, error_model="numpy", inline="always")
def inv_fade_speed(regen_min_speed_mps):
    """1 / the regeneration fade speed; infinite without a fade."""
    return 1.0 / regen_min_speed_mps if regen_min_speed_mps > 0.0 else math.inf


@njit(cache=True, error_model="numpy", inline="always")
def regen_fade(speed_mps, inv_fade):
    """Share of the regeneration envelope available: min(v / v_fade, 1), 1 without a fade."""
    return min(speed_mps * inv_fade, 1.0) if inv_fade < math.inf else 1.0
