"""The step physics every kernel shares, composed from the components' equations.

A parameter row (the `P` layout) becomes the components' constants (`motor_of`, `pack_of`,
`gear_of`, `loads_of`, `moving_mass_of`); the drive and regen envelopes combine the motor's
limits with what the pack delivers through the inverter beside the auxiliary load, and the
grip limit bounds the drive; `split_torque_nm` shares a torque demand
between the motor and the friction brakes, a braking step taking the regen envelope at
`regen_speed_mps`; `step_flows_w` gives every energy flow of a step, which `add_flows` books,
and `step_peak_w` its peak terminal power. The forward kernel (`kernel.py`), the fast path
(`fast.py`) and the three-phase motor (`abc.py`) call these, so a change here changes all
three.
"""

import math

import numpy as np
from numba import njit

from evpipe.components.battery import (
    charge_limit_a,
    current_for_power_a,
    pack_consts,
    power_max_w,
)
from evpipe.components.inverter import battery_power_w
from evpipe.components.motor import (
    KIND_MAP,
    drive_torque_max_nm,
    electrical_power_w,
    motor_consts,
    regen_torque_max_nm,
)
from evpipe.components.numerics import TAB_BATTERY, table_value
from evpipe.components.transmission import gear_consts, shaft_torque_nm, wheel_force_n
from evpipe.components.vehicle import (
    aero_coeff_kg_m,
    grade_load_n,
    moving_mass_kg,
    road_load_n,
    rolling_load_n,
    static_load_n,
    traction_force_max_n,
)
from evpipe.sim.layout import OUTPUTS, P

# Failure codes (0 = ok); the Python side turns them into one-line reasons.
FAIL_NONFINITE, FAIL_DEPLETED, FAIL_POWER, FAIL_SOC_MIN = 1, 2, 3, 4
#: Without a motor speed limit, the envelopes are tabulated up to this car speed [m/s].
ENVELOPE_SPEED_MAX_MPS = 100.0
V10_S = 10.0  # V10 is the speed at this time [s] ...
KMH_100 = 100.0 / 3.6  # ... and t_0-100 the time at this speed [m/s] (full demand only)

#: The energy flows of a step, in the order `step_flows_w` returns them (and `distance_m`, the
#: speed), each booked as flow x step length into the output of the same name.
FLOWS = ("e_chemical_j", "e_terminal_j", "e_internal_j", "e_inverter_j", "e_copper_j",
         "e_viscous_j", "e_gear_j", "e_wheel_pos_j", "e_rolling_j", "e_aero_j", "e_grade_j",
         "e_friction_brake_j", "e_aux_j", "distance_m")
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
def viscous_of(p, kind):
    """Viscous loss coefficient B of a parameter row (none for a map: its efficiency has it)."""
    return 0.0 if kind == KIND_MAP else p[P.motor_viscous_nm_s_per_rad]


@njit(cache=True, error_model="numpy", inline="always")
def pack_of(p):
    """The `PackConsts` of a parameter row."""
    return pack_consts(p[P.battery_n_series], p[P.battery_n_parallel],
                       p[P.battery_internal_resistance_ohm], p[P.cell_current_max_a],
                       p[P.cell_charge_current_max_a], p[P.cell_voltage_min_v],
                       p[P.cell_voltage_max_v], p[P.cell_capacity_ah], p[P.battery_soc_min],
                       p[P.battery_soc_max], p[P.battery_efficiency],
                       p[P.battery_voltage_nominal_v])


@njit(cache=True, error_model="numpy", inline="always")
def battery_efficiency(pc, tabs, p_term_w, tabled):
    """One-way battery efficiency at terminal power p_term_w and its reciprocal: the pack's
    constant times, where `tabled` (compile-time), the table's factor at the C-rate."""
    if tabled:
        eta = pc.eta * table_value(tabs[TAB_BATTERY], p_term_w * pc.inv_energy_wh)
        return eta, 1.0 / eta
    return pc.eta, pc.inv_eta


@njit(cache=True, error_model="numpy", inline="always")
def terminal_power_w(p_motor, eta_inv, inv_eta_inv, aux_w):
    """Terminal power of a motor-side power, through the inverter, the auxiliary load included
    [W]."""
    return battery_power_w(p_motor, eta_inv, inv_eta_inv) + aux_w


@njit(cache=True, error_model="numpy", inline="always")
def step_peak_w(m, pc, tabs, eta_inv, inv_eta_inv, aux_w, t_em, wm_end, voc, p_term,
                on_envelope, tabled):
    """A step's peak terminal power [W]: the larger of its mean, p_term, and the power of its
    torque at its end speed wm_end, where a car's power peaks as it gains speed (the mean lags
    the peak by about half the step's rise), the motor's power limit and what the pack delivers
    at OCV voc bounding it. On the drive envelope, whose torque the step takes at its mid speed
    or its end speed, the mean."""
    wm_p = min(wm_end, m.pmax / t_em) if t_em > 0.0 else wm_end
    p_end = terminal_power_w(electrical_power_w(m, tabs, t_em, wm_p, tabled), eta_inv,
                             inv_eta_inv, aux_w)
    p_end = min(p_end, power_max_w(pc, voc))
    return p_term if on_envelope else max(p_term, p_end)


@njit(cache=True, error_model="numpy", inline="always")
def regen_speed_mps(v, f_dem, f_res, h, inv_m_eff):
    """The speed at which a braking step takes its regen envelope: its predicted mid speed, the
    demanded force f_dem against the road load f_res (the envelope rises as the car slows, so
    the start's would regenerate less than the step can, by about half its fall)."""
    return max(v + 0.5 * h * inv_m_eff * min(f_dem - f_res, 0.0), 0.0)


@njit(cache=True, error_model="numpy", inline="always")
def electric_draw(m, pc, tabs, eta_inv, inv_eta_inv, aux_w, t_em, wm, voc, tabled):
    """The electrical side of a motor torque t_em at motor speed wm and OCV voc: motor power,
    terminal power (with the auxiliary load), the battery's efficiency and its reciprocal, and
    the pack current [W, W, -, -, A]."""
    p_motor = electrical_power_w(m, tabs, t_em, wm, tabled)
    p_term = terminal_power_w(p_motor, eta_inv, inv_eta_inv, aux_w)
    eta_b, inv_eta_b = battery_efficiency(pc, tabs, p_term, tabled)
    return p_motor, p_term, eta_b, inv_eta_b, current_for_power_a(pc, p_term, voc, eta_b,
                                                                  inv_eta_b)


@njit(cache=True, error_model="numpy", inline="always")
def gear_of(p):
    """The `GearConsts` of a parameter row."""
    return gear_consts(p[P.transmission_gear_ratio], p[P.transmission_wheel_radius_m],
                       p[P.transmission_efficiency])


@njit(cache=True, error_model="numpy", inline="always")
def moving_mass_of(p):
    """Moving mass of a parameter row [kg] (`vehicle.moving_mass_kg`)."""
    r_w = p[P.transmission_wheel_radius_m]
    return moving_mass_kg(p[P.vehicle_mass_kg], p[P.motor_inertia_kg_m2],
                          p[P.transmission_gear_ratio] / r_w,
                          p[P.vehicle_wheel_inertia_kg_m2] * p[P.vehicle_wheel_count], r_w)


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
def drive_power_max_w(pc, eta_inv, voc, aux_w):
    """Largest motor-side power the pack delivers through the inverter at OCV voc, beside the
    auxiliary load aux_w [W]."""
    return eta_inv * max(power_max_w(pc, voc) - aux_w, 0.0)


@njit(cache=True, error_model="numpy", inline="always")
def charge_power_max_w(pc, inv_eta_inv, voc, soc, aux_w):
    """Largest motor-side power the pack (at OCV voc and soc) and the auxiliary load aux_w
    accept through the inverter [W]."""
    i_chg = charge_limit_a(pc, voc, soc)
    return ((voc + i_chg * pc.r_pack) * i_chg + aux_w) * inv_eta_inv


@njit(cache=True, error_model="numpy", inline="always")
def traction_nm(gc, m_eff, accel_max, f_res, drag_nm):
    """Motor torque at the grip limit [N.m] (infinite without one)."""
    return shaft_torque_nm(gc, traction_force_max_n(m_eff, accel_max, f_res)) + drag_nm


@njit(cache=True, error_model="numpy", inline="always")
def drive_nm(m, pc, tabs, eta_inv, mod_max, wm, voc, aux_w, tabled):
    """Drive torque envelope of the motor [N.m]: its limits fed by the pack through the inverter
    (the grip limit, `traction_nm`, is the vehicle's)."""
    return drive_torque_max_nm(m, tabs, wm, mod_max * voc * 0.5,
                               drive_power_max_w(pc, eta_inv, voc, aux_w), tabled)


@njit(cache=True, error_model="numpy", inline="always")
def regen_nm(m, pc, tabs, inv_eta_inv, wm, voc, soc, aux_w, tabled):
    """Regen torque envelope [N.m, magnitude]: what the pack accepts, through the inverter."""
    return regen_torque_max_nm(m, tabs, wm,
                               charge_power_max_w(pc, inv_eta_inv, voc, soc, aux_w), tabled)


@njit(cache=True, error_model="numpy")
def drive_limit_nm(p, kind, wm, voc, tabs):
    """Drive torque envelope of the motor [N.m] of a parameter row at motor speed wm and pack
    OCV voc (`traction_limit_nm` is the grip's)."""
    return drive_nm(motor_of(p, kind), pack_of(p), tabs, p[P.inverter_efficiency],
                    p[P.inverter_modulation_max], wm, voc, p[P.vehicle_aux_power_w], True)


@njit(cache=True, error_model="numpy")
def regen_limit_nm(p, kind, wm, voc, soc, tabs):
    """Regen torque envelope [N.m, magnitude] of a parameter row."""
    return regen_nm(motor_of(p, kind), pack_of(p), tabs, 1.0 / p[P.inverter_efficiency], wm,
                    voc, soc, p[P.vehicle_aux_power_w], True)


@njit(cache=True, error_model="numpy")
def traction_limit_nm(p, kind, v, grade):
    """Motor torque at the grip limit of a parameter row at speed v [N.m]."""
    gc = gear_of(p)
    f_static, _, _, aero_k = loads_of(p, grade)
    return traction_nm(gc, moving_mass_of(p), p[P.vehicle_traction_accel_max_mps2],
                       road_load_n(v, f_static, aero_k), viscous_of(p, kind) * gc.k_g * v)


@njit(cache=True, error_model="numpy", inline="always")
def envelope_span_rad_s(p):
    """Motor speeds the envelopes are tabulated over: up to wmax, or to the motor speed at
    ENVELOPE_SPEED_MAX_MPS without a speed limit."""
    k_g = p[P.transmission_gear_ratio] / p[P.transmission_wheel_radius_m]
    return min(p[P.motor_speed_max_rad_s], ENVELOPE_SPEED_MAX_MPS * k_g)


#: Speed change [m/s] below which a step keeps the drive envelope's secant of the step before.
SECANT_DV_MPS = 1e-6


@njit(cache=True, error_model="numpy", inline="always")
def envelope_secant(t_drive, t_drive_prev, v, v_prev, d_t_prev, d_v_prev):
    """Secant (dT, dv) of the drive envelope along the car speed through this and the previous
    step's envelope, where it falls (dT = 0 where it rises); the previous secant while the speed
    stands still (at an equilibrium it would be round-off). Kept as a pair: a step divides by
    it once (`envelope_at_end_nm`)."""
    dv = v - v_prev
    d_t = t_drive - t_drive_prev
    moved = abs(dv) > SECANT_DV_MPS and math.isfinite(d_t)  # not on a lane's first step (NaN)
    falls = d_t * dv < 0.0
    return ((d_t if falls else 0.0) if moved else d_t_prev), (dv if moved else d_v_prev)


@njit(cache=True, error_model="numpy", inline="always")
def taper_secant(m, gc, t_env, wm, d_t, d_v):
    """The envelope's secant (dT, dv), steepened to the speed taper's slope where the step starts
    inside the taper (`speed_taper`) and the secant falls less steeply, as a secant through the
    step that crossed the taper's start does: there the envelope is a slowly varying limit times
    (wmax - wm) / band, so its slope along the car speed is -T k_g / (wmax - wm)."""
    inside = m.wmax - 1.0 / m.inv_band < wm < m.wmax
    slope = -t_env * gc.k_g / max(m.wmax - wm, 1e-9)
    secant = d_t / d_v if d_v != 0.0 else 0.0
    return (slope, 1.0) if inside and slope < secant else (d_t, d_v)


@njit(cache=True, error_model="numpy", inline="always")
def envelope_at_end_nm(gc, t_drive, d_t, d_v, drag_nm, f_res, h, inv_m_eff):
    """Drive envelope at the end of a step of length h taken on it [N.m] (linearised backward
    Euler along the envelope's secant d_t / d_v, `envelope_secant`).

    On the envelope m v' = F(T(v)) - F_res; with T(v + x) = T(v) + x d_t / d_v the step's speed
    change is x = h F0 / m / (1 - c d_t / d_v), c = h k / m, and the torque at its end
    T + d_t (h F0 / m) / (d_v - c d_t). Where the envelope falls steeply (at the voltage limit of
    a large Emf x Rg the torque drops to zero within about 1 rad/s), a car held there stays on
    its balance of forces instead of jumping over the fall and coasting back; where the envelope
    is flat (d_t = 0) this is the explicit step.
    """
    k = gc.kge if t_drive >= drag_nm else gc.kg_per_eta
    dv_explicit = h * inv_m_eff * (k * (t_drive - drag_nm) - f_res)
    return t_drive + d_t * dv_explicit / (d_v - h * inv_m_eff * k * d_t) if d_t != 0.0 \
        else t_drive


@njit(cache=True, error_model="numpy", inline="always")
def fall_unseen(gc, d_t, d_v, h, inv_m_eff):
    """Whether the envelope's secant shows no steep fall (a slope that would damp a step by less
    than half): a step from there may cross a fall the secant does not know yet."""
    return d_t == 0.0 or d_t * d_v * h * inv_m_eff * gc.kge > -(d_v * d_v)


@njit(cache=True, error_model="numpy", inline="always")
def reach_mps(v, v_new):
    """Speed a step from v to v_new would reach with one more step of its length."""
    return v_new + abs(v_new - v)


@njit(cache=True, error_model="numpy", inline="always")
def split_torque_nm(t_req, t_drive, t_regen):
    """Motor torque for a shaft-torque demand: up to the drive envelope when driving, down to the
    regen envelope t_regen when braking (the friction brakes take the rest)."""
    return min(t_req, t_drive) if t_req >= 0.0 else max(t_req, -t_regen)


@njit(cache=True, error_model="numpy")
def _net_full_force_n(p, kind, voc, grade, v, tabs):
    """Tractive force at full demand minus road load, at speed v [N]."""
    gc = gear_of(p)
    wm = gc.k_g * v
    t_drive = min(drive_limit_nm(p, kind, wm, voc, tabs), traction_limit_nm(p, kind, v, grade))
    f_static, _, _, aero_k = loads_of(p, grade)
    return (wheel_force_n(gc, t_drive - viscous_of(p, kind) * wm)
            - road_load_n(v, f_static, aero_k))


@njit(cache=True, error_model="numpy")
def terminal_speed_mps(p, kind, voc, grade, tabs):
    """Top speed under sustained full demand: root of the steady force balance (bisection)."""
    if _net_full_force_n(p, kind, voc, grade, 0.0, tabs) <= 0.0:
        return 0.0
    v_lo = 0.0
    v_hi = envelope_span_rad_s(p) * p[P.transmission_wheel_radius_m] \
        / p[P.transmission_gear_ratio]
    for _ in range(60):
        v_mid = 0.5 * (v_lo + v_hi)
        if _net_full_force_n(p, kind, voc, grade, v_mid, tabs) > 0.0:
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
def state_failure(v, soc, soc_min):
    """Failure code of the state after a step: diverged, battery empty (SoC 0) or at its
    soc_min, or 0 while it is fine.

    Without branches: a chain of returns becomes a switch, which stops the vectoriser.
    """
    finite = math.isfinite(v) and math.isfinite(soc)
    return (FAIL_NONFINITE * (not finite) + FAIL_DEPLETED * (finite and soc <= 0.0)
            + FAIL_SOC_MIN * (finite and 0.0 < soc <= soc_min))


@njit(cache=True, error_model="numpy", inline="always")
def step_flows_w(voc, current, p_term, aux_w, p_motor, t_em, drag_nm, f_motor, wm_mid, v,
                 v_new, inv_h, m_eff, roll_n, grade_n, f_res):
    """The energy flows of a step [W] (the speed last), in FLOWS order.

    Evaluated at the step's mean speed, they balance exactly: chemical = internal + inverter +
    copper + viscous + gear + rolling + aero + grade + friction brake + aux + d(kinetic) / dt.
    The battery's internal loss is chemical minus terminal power (I^2 R for cells, the
    efficiency's loss for an energy store); the friction brakes take what the speed change
    leaves of the motor's and the road's forces.
    """
    v_mid = 0.5 * (v + v_new)
    f_other = m_eff * (v_new - v) * inv_h - f_motor  # = f_fb - f_res as applied
    p_wheel = f_motor * v_mid
    p_chem = voc * current
    return (p_chem, p_term, p_chem - p_term, p_term - aux_w - p_motor,
            p_motor - t_em * wm_mid, drag_nm * wm_mid, (t_em - drag_nm) * wm_mid - p_wheel,
            max(p_wheel, 0.0), roll_n * v_mid, (f_res - roll_n - grade_n) * v_mid,
            grade_n * v_mid, -(f_other + f_res) * v_mid, aux_w, v_mid)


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
    acc[at + 13 * stride] += flows[13] * h


@njit(cache=True, error_model="numpy")
def flows_to_outputs(acc, at, stride, out):
    """Copy booked flows (as `add_flows` laid them out) into their OUTPUTS columns."""
    for i in range(len(FLOW_COLUMNS)):
        out[FLOW_COLUMNS[i]] = acc[at + i * stride]
