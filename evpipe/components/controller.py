"""The speed controller (the paper's PID_Voltage) and the braking split."""

from dataclasses import dataclass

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
