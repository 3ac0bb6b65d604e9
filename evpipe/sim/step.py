"""The step physics every kernel shares, composed from the components' equations.

A parameter row (the `P` layout) becomes the components' constants (`motor_of`, `pack_of`,
`gear_of`, `loads_of`, `moving_mass_of`); the drive and regen envelopes combine the motor's
limits with what the pack delivers through the inverter; `split_torque_nm` shares a torque demand
between the motor and the friction brakes; `step_flows_w` gives every energy flow of a step,
which `add_flows` books. The forward kernel (`kernel.py`), the fast path (`fast.py`) and the
three-phase motor (`abc.py`) call these, so a change here changes all three.
"""

import math

import numpy as np
from numba import njit

from evpipe.components.battery import charge_limit_a, discharge_limit_a, pack_consts
from evpipe.components.motor import drive_torque_max_nm, motor_consts, regen_torque_max_nm
from evpipe.components.transmission import gear_consts, wheel_force_n
from evpipe.components.vehicle import (
    aero_coeff_kg_m,
    grade_load_n,
    moving_mass_kg,
    road_load_n,
    rolling_load_n,
    static_load_n,
)
from evpipe.sim.layout import OUTPUTS, P

# Failure codes (0 = ok); the Python side turns them into one-line reasons.
FAIL_NONFINITE, FAIL_DEPLETED, FAIL_POWER = 1, 2, 3
V10_S = 10.0  # V10 is the speed at this time [s] ...
KMH_100 = 100.0 / 3.6  # ... and t_0-100 the time at this speed [m/s] (full demand only)

#: The energy flows of a step, in the order `step_flows_w` returns them (and `distance_m`, the
#: speed), each booked as flow x step length into the output of the same name.
FLOWS = ("e_chemical_j", "e_terminal_j", "e_internal_j", "e_inverter_j", "e_copper_j",
         "e_viscous_j", "e_gear_j", "e_wheel_pos_j", "e_rolling_j", "e_aero_j", "e_grade_j",
         "e_friction_brake_j", "distance_m")
#: The OUTPUTS column of each flow.
FLOW_COLUMNS = tuple(OUTPUTS.index(name) for name in FLOWS)


@njit(cache=True, error_model="numpy", inline="always")
def motor_of(p, kind):
    """The `MotorConsts` of a parameter row."""
    return motor_consts(kind, p[P.motor_power_max_w], p[P.motor_torque_max_nm],
                        p[P.motor_speed_max_rad_s], p[P.motor_speed_taper_rad_s],
                        p[P.motor_emf_nm_per_a], p[P.motor_resistance_ohm], p[P.motor_pole_pairs],
                        p[P.motor_inductance_h] - p[P.motor_mutual_inductance_h],
                        p[P.motor_phase_current_max_a])


@njit(cache=True, error_model="numpy", inline="always")
def pack_of(p):
    """The `PackConsts` of a parameter row."""
    return pack_consts(p[P.battery_n_series], p[P.battery_n_parallel],
                       p[P.battery_internal_resistance_ohm], p[P.cell_current_max_a],
                       p[P.cell_charge_current_max_a], p[P.cell_voltage_min_v],
                       p[P.cell_voltage_max_v], p[P.cell_capacity_ah])


@njit(cache=True, error_model="numpy", inline="always")
def gear_of(p):
    """The `GearConsts` of a parameter row."""
    return gear_consts(p[P.transmission_gear_ratio], p[P.transmission_wheel_radius_m],
                       p[P.transmission_efficiency])


@njit(cache=True, error_model="numpy", inline="always")
def moving_mass_of(p):
    """Moving mass of a parameter row [kg] (`vehicle.moving_mass_kg`)."""
    k_g = p[P.transmission_gear_ratio] / p[P.transmission_wheel_radius_m]
    return moving_mass_kg(p[P.vehicle_mass_kg], p[P.motor_inertia_kg_m2], k_g)


@njit(cache=True, error_model="numpy")
def moving_masses(params):
    """Moving mass of every row of a parameter matrix [kg]."""
    out = np.empty(params.shape[0])
    for i in range(params.shape[0]):
        out[i] = moving_mass_of(params[i])
    return out


@njit(cache=True, error_model="numpy", inline="always")
def loads_of(p, grade):
    """Road-load parts of a parameter row on a grade: (static, rolling, grade) [N] and the
    aerodynamic coefficient [kg/m]."""
    m, crr, g = p[P.vehicle_mass_kg], p[P.vehicle_rolling_coefficient], p[P.vehicle_gravity_mps2]
    return (static_load_n(m, crr, grade, g), rolling_load_n(m, crr, grade, g),
            grade_load_n(m, grade, g),
            aero_coeff_kg_m(p[P.vehicle_air_density_kg_m3], p[P.vehicle_frontal_area_m2],
                            p[P.vehicle_drag_coefficient]))


@njit(cache=True, error_model="numpy", inline="always")
def drive_power_max_w(pc, eta_inv, voc):
    """Largest motor-side power the pack delivers through the inverter at OCV voc [W]."""
    i_dis = discharge_limit_a(pc, voc)
    return eta_inv * (voc - i_dis * pc.r_pack) * i_dis


@njit(cache=True, error_model="numpy", inline="always")
def charge_power_max_w(pc, inv_eta_inv, voc):
    """Largest motor-side power the pack accepts through the inverter at OCV voc [W]."""
    i_chg = charge_limit_a(pc, voc)
    return (voc + i_chg * pc.r_pack) * i_chg * inv_eta_inv


@njit(cache=True, error_model="numpy", inline="always")
def drive_nm(m, pc, eta_inv, mod_max, wm, voc):
    """Drive torque envelope [N.m]: the motor's limits fed by the pack through the inverter."""
    return drive_torque_max_nm(m, wm, mod_max * voc * 0.5, drive_power_max_w(pc, eta_inv, voc))


@njit(cache=True, error_model="numpy", inline="always")
def regen_nm(m, pc, inv_eta_inv, wm, voc):
    """Regen torque envelope [N.m, magnitude]: what the pack accepts, through the inverter."""
    return regen_torque_max_nm(m, wm, charge_power_max_w(pc, inv_eta_inv, voc))


@njit(cache=True, error_model="numpy")
def drive_limit_nm(p, kind, wm, voc):
    """Drive torque envelope [N.m] of a parameter row at motor speed wm and pack OCV voc."""
    return drive_nm(motor_of(p, kind), pack_of(p), p[P.inverter_efficiency],
                    p[P.inverter_modulation_max], wm, voc)


@njit(cache=True, error_model="numpy")
def regen_limit_nm(p, kind, wm, voc):
    """Regen torque envelope [N.m, magnitude] of a parameter row."""
    return regen_nm(motor_of(p, kind), pack_of(p), 1.0 / p[P.inverter_efficiency], wm, voc)


@njit(cache=True, error_model="numpy", inline="always")
def split_torque_nm(t_req, t_drive, t_regen):
    """Motor torque for a shaft-torque demand: up to the drive envelope when driving, down to the
    regen envelope t_regen when braking (the friction brakes take the rest)."""
    return min(t_req, t_drive) if t_req >= 0.0 else max(t_req, -t_regen)


@njit(cache=True, error_model="numpy")
def _net_full_force_n(p, kind, voc, grade, v):
    """Tractive force at full demand minus road load, at speed v [N]."""
    gc = gear_of(p)
    wm = gc.k_g * v
    t_drive = drive_limit_nm(p, kind, wm, voc)
    f_static, _, _, aero_k = loads_of(p, grade)
    return (wheel_force_n(gc, t_drive - p[P.motor_viscous_nm_s_per_rad] * wm)
            - road_load_n(v, f_static, aero_k))


@njit(cache=True, error_model="numpy")
def terminal_speed_mps(p, kind, voc, grade):
    """Top speed under sustained full demand: root of the steady force balance (bisection)."""
    if _net_full_force_n(p, kind, voc, grade, 0.0) <= 0.0:
        return 0.0
    v_lo = 0.0
    v_hi = p[P.motor_speed_max_rad_s] * p[P.transmission_wheel_radius_m] \
        / p[P.transmission_gear_ratio]
    for _ in range(60):
        v_mid = 0.5 * (v_lo + v_hi)
        if _net_full_force_n(p, kind, voc, grade, v_mid) > 0.0:
            v_lo = v_mid
        else:
            v_hi = v_mid
    return 0.5 * (v_lo + v_hi)


@njit(cache=True, error_model="numpy", inline="always")
def speed_at_mps(t, t0, h, v0, v1):
    """Speed at time t of a step from speed v0 at t0 to v1 at t0 + h (linear within the step)."""
    return v0 + (v1 - v0) * (t - t0) / h


@njit(cache=True, error_model="numpy", inline="always")
def time_at_s(v, t0, h, v0, v1):
    """Time at which a step from speed v0 at t0 to v1 at t0 + h passes speed v."""
    return t0 + h * (v - v0) / (v1 - v0)


@njit(cache=True, error_model="numpy", inline="always")
def state_failure(v, soc):
    """Failure code of the state after a step: diverged, battery empty, or 0 while it is fine.

    Without branches: a chain of returns becomes a switch, which stops the vectoriser.
    """
    finite = math.isfinite(v) and math.isfinite(soc)
    return FAIL_NONFINITE * (not finite) + FAIL_DEPLETED * (finite and soc <= 0.0)


@njit(cache=True, error_model="numpy", inline="always")
def step_flows_w(voc, current, r_pack, p_term, p_motor, t_em, drag_nm, f_motor, wm_mid, v,
                 v_new, inv_h, m_eff, roll_n, grade_n, f_res):
    """The energy flows of a step [W] (the speed last), in FLOWS order.

    Evaluated at the step's mean speed, they balance exactly: chemical = internal + inverter +
    copper + viscous + gear + rolling + aero + grade + friction brake + d(kinetic) / dt. The
    friction brakes take what the speed change leaves of the motor's and the road's forces.
    """
    v_mid = 0.5 * (v + v_new)
    f_other = m_eff * (v_new - v) * inv_h - f_motor  # = f_fb - f_res as applied
    p_wheel = f_motor * v_mid
    return (voc * current, p_term, current * current * r_pack, p_term - p_motor,
            p_motor - t_em * wm_mid, drag_nm * wm_mid, (t_em - drag_nm) * wm_mid - p_wheel,
            max(p_wheel, 0.0), roll_n * v_mid, (f_res - roll_n - grade_n) * v_mid,
            grade_n * v_mid, -(f_other + f_res) * v_mid, v_mid)


@njit(cache=True, error_model="numpy", inline="always")
def add_flows(acc, at, stride, flows, h):
    """Book the flows over a step of length h into acc[at + i stride] (FLOWS order).

    Written out flow by flow and without branches: either would stop the forward kernel's
    vectoriser (a lane that does not commit its step books h = 0 of finite flows).
    """
    acc[at] += flows[0] * h
    acc[at + stride] += flows[1] * h
    acc[at + 2 * stride] += flows[2] * h
    acc[at + 3 * stride] += flows[3] * h
    acc[at + 4 * stride] += flows[4] * h
    acc[at + 5 * stride] += flows[5] * h
    acc[at + 6 * stride] += flows[6] * h
    acc[at + 7 * stride] += flows[7] * h
    acc[at + 8 * stride] += flows[8] * h
    acc[at + 9 * stride] += flows[9] * h
    acc[at + 10 * stride] += flows[10] * h
    acc[at + 11 * stride] += flows[11] * h
    acc[at + 12 * stride] += flows[12] * h


@njit(cache=True, error_model="numpy")
def flows_to_outputs(acc, at, stride, out):
    """Copy booked flows (as `add_flows` laid them out) into their OUTPUTS columns."""
    for i in range(len(FLOW_COLUMNS)):
        out[FLOW_COLUMNS[i]] = acc[at + i * stride]
