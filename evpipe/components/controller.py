"""The speed controller (the paper's PID_Voltage) and the braking split."""

import math
from collections import namedtuple
from dataclasses import dataclass

import numpy as np
from numba import njit

from evpipe.components.base import param


@dataclass(frozen=True)
class Controller:
    """PID on the speed error; its output is an acceleration demand scaled by the moving mass.
    The continuous controller, integrated exactly over each step (`tracking_consts`).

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


#: The PID loop's exact step (`tracking_consts`): the speed error e and its integral I after a
#: step of length h, as weights of e, I and the loop's input u at the step's start.
TrackingConsts = namedtuple("TrackingConsts", "e_e e_i e_u i_e i_i i_u")


@njit(cache=True, error_model="numpy")
def tracking_consts(kp, ki, kd, h):
    """The `TrackingConsts` of a step of length h of a car that meets its demand.

    Such a car's acceleration is the demand a = kp e + ki I + kd e' less the road load's
    deceleration; with a reference r rising at r' over the step and the road load held at its
    start, the loop is linear, (1 + kd) e' = -kp e - ki I + u with u = r' + F_res / m_eff, and
    I' = e. Its exact step is the exponential of that system's matrix (`_expm3`), so the step
    length sets no lag of its own on a ramp (an Euler step lags by about r' h / 2).
    """
    g = 1.0 / (1.0 + kd)
    x = _expm3(np.array([[-kp * g * h, -ki * g * h, g * h], [h, 0.0, 0.0], [0.0, 0.0, 0.0]]))
    return TrackingConsts(x[0, 0], x[0, 1], x[0, 2], x[1, 0], x[1, 1], x[1, 2])


@njit(cache=True, error_model="numpy")
def _expm3(a):
    """exp(a) of a 3 x 3 matrix: its Taylor series at a / 2^s, where the norm is at most 1/2
    (20 terms leave 1e-24), squared s times."""
    norm = np.abs(a).sum(axis=1).max()
    s = max(0, int(math.ceil(math.log2(norm / 0.5)))) if norm > 0.5 else 0
    x = a / 2.0 ** s
    out, term = np.eye(3), np.eye(3)
    for j in range(1, 21):
        term = _mul3(term, x) / j
        out += term
    for _ in range(s):
        out = _mul3(out, out)
    return out


@njit(cache=True, error_model="numpy")
def _mul3(a, b):
    """a @ b of 3 x 3 matrices (numba's matmul would call BLAS)."""
    out = np.zeros((3, 3))
    for i in range(3):
        for j in range(3):
            for k in range(3):
                out[i, j] += a[i, k] * b[k, j]
    return out


@njit(cache=True, error_model="numpy", inline="always")
def loop_input(rise, inv_h, f_res, inv_m_eff, v):
    """The loop's input u over a step (`tracking_consts`): the reference's slope, plus the road
    load's deceleration while the car moves (at standstill static friction holds it)."""
    return rise * inv_h + (f_res * inv_m_eff if v > 0.0 else 0.0)


@njit(cache=True, error_model="numpy", inline="always")
def tracking_step(tc, err, integ, u, inv_h, brake_max):
    """The step's mean acceleration demand, floored at the largest braking demand, and the
    integral at its end: `tracking_consts` over a step from error err and integral integ, with
    input u (the reference's slope plus the road load's deceleration)."""
    e_end = tc.e_e * err + tc.e_i * integ + tc.e_u * u
    integ_end = tc.i_e * err + tc.i_i * integ + tc.i_u * u
    return max(u + (err - e_end) * inv_h, -brake_max), integ_end


@njit(cache=True, error_model="numpy", inline="always")
def braking_saturated(a_cmd, brake_max, err):
    """The demand sits at the braking floor while the car is too fast."""
    return a_cmd <= -brake_max and err < 0.0


@njit(cache=True, error_model="numpy", inline="always")
def drive_saturated(t_req, t_drive, err):
    """The torque demand exceeds the drive envelope while the car is too slow."""
    return t_req > t_drive and err > 0.0


@njit(cache=True, error_model="numpy", inline="always")
def integrated(integ, integ_end, saturated, held, err, rise, h):
    """The integral after a step of length h: frozen while the output saturates (anti-windup);
    the exact step's (`tracking_step`) while the car meets its demand; while brakes hold it at
    standstill (held), that of the error it had, err rising by rise over the step."""
    if saturated:
        return integ
    return integ + (err + 0.5 * rise) * h if held else integ_end


@njit(cache=True, error_model="numpy", inline="always")
def inv_fade_speed(regen_min_speed_mps):
    """1 / the regeneration fade speed; infinite without a fade."""
    return 1.0 / regen_min_speed_mps if regen_min_speed_mps > 0.0 else math.inf


@njit(cache=True, error_model="numpy", inline="always")
def regen_fade(speed_mps, inv_fade):
    """Share of the regeneration envelope available: min(v / v_fade, 1), 1 without a fade."""
    return min(speed_mps * inv_fade, 1.0) if inv_fade < math.inf else 1.0
