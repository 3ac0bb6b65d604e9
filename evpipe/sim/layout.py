"""The kernels' array layouts, each declared once as a tuple of names.

`layout` turns such a tuple into an IntEnum of index constants. numba compiles an IntEnum
member read from a module global as a constant, so `p[P.vehicle_mass_kg]` or `S[L.v + l]` index
at a fixed offset, as a literal would (which is what keeps the forward kernel's lanes
vectorising), while Python code indexes numpy arrays with the same members.
"""

from __future__ import annotations

import enum

from evpipe.components import COMPONENTS
from evpipe.components.base import numeric_fields


def layout(name: str, names: tuple[str, ...], stride: int = 1,
           module: str = __name__) -> type[enum.IntEnum]:
    """An IntEnum `name` of module `module` with member `n` (dots as underscores) = its position
    in `names` times `stride`."""
    members = {n.replace(".", "_"): i * stride for i, n in enumerate(names)}
    if len(members) != len(names):
        raise ValueError(f"layout {name}: names must be unique after dots become underscores")
    return enum.IntEnum(name, members, module=module)


#: Columns of the parameter matrix (one row per design): every numeric field of every component,
#: in `COMPONENTS` order, as `section.field`.
PARAMS = tuple(f"{section}.{f.name}" for section, cls in COMPONENTS.items()
               for f in numeric_fields(cls))
P = layout("P", PARAMS)

#: Scalar results per design, accumulated inside the loop (no traces needed). v10_mps and
#: t_100kmh_s are recorded under full demand only (the acceleration test); NaN otherwise.
OUTPUTS = (
    "distance_m", "max_abs_error_mps", "sum_sq_error", "n_error", "soc_end", "e_terminal_j",
    "e_wheel_pos_j", "p_terminal_peak_w", "v_max_reached_mps", "v10_mps", "t_100kmh_s",
    "v_terminal_mps", "e_chemical_j", "e_internal_j", "e_inverter_j", "e_copper_j", "e_viscous_j",
    "e_gear_j", "e_rolling_j", "e_aero_j", "e_grade_j", "e_friction_brake_j", "ke_start_j",
    "ke_end_j", "e_aux_j",
)
O = layout("O", OUTPUTS)

#: chemical energy = sum of these + kinetic energy change (the energy-balance identity).
ENERGY_TERMS = ("e_internal_j", "e_inverter_j", "e_copper_j", "e_viscous_j", "e_gear_j",
                "e_rolling_j", "e_aero_j", "e_grade_j", "e_friction_brake_j", "e_aux_j")

#: Channels of a trace row.
TRACES = ("speed_ref_mps", "speed_mps", "soc", "current_a", "power_w", "torque_nm",
          "motor_speed_rad_s")
T = layout("T", TRACES)
