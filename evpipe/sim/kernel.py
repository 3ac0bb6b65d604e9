"""The forward-facing, fixed-step simulation kernel: N designs over one speed trace.

Free of I/O and of Python work per step: one numba loop per design (parallel over designs) that
composes the component functions. Each step: the PID demand, the motor envelope at the present
speed, the torque and force split, the speed update, then the electrical side at the step's mean
speed, so that every energy flow is accounted for exactly (see `ENERGY_TERMS`).
"""

import math

import numpy as np
from numba import njit, prange

from evpipe.components.battery import (
    charge_limit_a,
    current_for_power_a,
    discharge_limit_a,
    open_circuit_v,
)
from evpipe.components.inverter import battery_power_w
from evpipe.components.motor import drive_torque_max_nm, electric_power_w, regen_torque_max_nm
from evpipe.components.transmission import shaft_torque_nm, wheel_force_n
from evpipe.components.vehicle import road_load_n

# Column order of the parameter matrix (one row per design). Kept in this file so that a change
# invalidates numba's on-disk cache together with the code that reads it.
PARAMS = (
    "vehicle.mass_kg", "vehicle.frontal_area_m2", "vehicle.drag_coefficient",
    "vehicle.rolling_coefficient", "vehicle.air_density_kg_m3", "vehicle.gravity_mps2",
    "cell.capacity_ah", "cell.mass_kg", "cell.voltage_nominal_v", "cell.voltage_max_v",
    "cell.voltage_min_v", "cell.current_max_a", "cell.charge_current_max_a",
    "battery.n_series", "battery.n_parallel", "battery.soc_init", "battery.internal_resistance_ohm",
    "inverter.efficiency", "inverter.modulation_max",
    "motor.power_max_w", "motor.torque_max_nm", "motor.speed_max_rad_s", "motor.speed_taper_rad_s",
    "motor.emf_nm_per_a", "motor.resistance_ohm", "motor.inductance_h",
    "motor.mutual_inductance_h", "motor.pole_pairs", "motor.inertia_kg_m2",
    "motor.viscous_nm_s_per_rad", "motor.phase_current_max_a",
    "transmission.gear_ratio", "transmission.efficiency", "transmission.wheel_radius_m",
    "controller.kp_per_s", "controller.ki_per_s2", "controller.kd",
    "controller.brake_decel_max_mps2", "controller.regen_min_speed_mps",
)
(M_KG, AREA, CD, CRR, RHO, G, CAP_AH, CELL_KG, _VNOM, VCELL_MAX, VCELL_MIN, ICELL_MAX, ICELL_CHG,
 NS, NP, SOC0, RCELL, ETA_INV, MOD_MAX, PMAX, CMAX, WMAX, WBAND, EMF, R_PH, L_PH, M_PH, POLES,
 J_ROT, B_VISC, IPH_MAX, RG, ETA_G, RW, KP, KI, KD, BRAKE_MAX, V_REGEN) = range(len(PARAMS))

# Scalar results per design, accumulated inside the loop (no traces needed).
OUTPUTS = (
    "distance_m", "max_abs_error_mps", "sum_sq_error", "n_error", "soc_end", "e_terminal_j",
    "e_wheel_pos_j", "p_terminal_peak_w", "v_max_reached_mps", "v10_mps", "t_100kmh_s",
    "v_terminal_mps", "e_chemical_j", "e_internal_j", "e_inverter_j", "e_copper_j", "e_viscous_j",
    "e_gear_j", "e_rolling_j", "e_aero_j", "e_grade_j", "e_friction_brake_j", "ke_start_j",
    "ke_end_j",
)
(O_DIST, O_MAXERR, O_SSE, O_NERR, O_SOC, O_ETERM, O_EWPOS, O_PPEAK, O_VMAXR, O_V10, O_T100,
 O_VTERM, O_ECHEM, O_EINT, O_EINV, O_ECU, O_EVISC, O_EGEAR, O_EROLL, O_EAERO, O_EGRADE, O_EBRAKE,
 O_KE0, O_KE1) = range(len(OUTPUTS))
#: chemical energy = sum of these + kinetic energy change (the energy-balance identity).
ENERGY_TERMS = ("e_internal_j", "e_inverter_j", "e_copper_j", "e_viscous_j", "e_gear_j",
                "e_rolling_j", "e_aero_j", "e_grade_j", "e_friction_brake_j")

TRACES = ("speed_ref_mps", "speed_mps", "soc", "current_a", "power_w", "torque_nm",
          "motor_speed_rad_s")
# Failure codes (0 = ok); the Python side turns them into one-line reasons.
FAIL_NONFINITE, FAIL_DEPLETED, FAIL_POWER = 1, 2, 3

KMH_100 = 100.0 / 3.6


@njit(cache=True)
def _limits(p, kind, wm, voc):
    """Drive and regen torque envelopes [N.m] at motor speed wm and pack OCV voc."""
    ns, npar, rcell = p[NS], p[NP], p[RCELL]
    r_pack = ns * rcell / npar
    i_dis = discharge_limit_a(voc, ns, npar, rcell, p[ICELL_MAX], p[VCELL_MIN])
    i_chg = charge_limit_a(voc, ns, npar, rcell, p[ICELL_CHG], p[VCELL_MAX])
    eta = p[ETA_INV]
    p_elec_max = eta * (voc - i_dis * r_pack) * i_dis
    p_elec_chg = (voc + i_chg * r_pack) * i_chg / eta
    x = p[POLES] * wm * (p[L_PH] - p[M_PH])
    v_avail = p[MOD_MAX] * voc / 2.0
    t_drive = drive_torque_max_nm(kind, wm, v_avail, p_elec_max, p[PMAX], p[CMAX], p[WMAX],
                                  p[WBAND], p[EMF], p[R_PH], x, p[IPH_MAX])
    t_regen = regen_torque_max_nm(kind, wm, p_elec_chg, p[PMAX], p[CMAX], p[EMF], p[R_PH],
                                  p[IPH_MAX])
    return t_drive, t_regen


@njit(cache=True)
def _road_load(p, v, grade):
    return road_load_n(v, p[M_KG], p[CRR], grade, p[RHO], p[AREA], p[CD], p[G])


@njit(cache=True)
def _net_full_force_n(p, kind, voc, grade, v):
    """Tractive force at full demand minus road load, at speed v [N]."""
    k_g = p[RG] / p[RW]
    wm = k_g * v
    t_drive, _ = _limits(p, kind, wm, voc)
    return wheel_force_n(t_drive - p[B_VISC] * wm, k_g, p[ETA_G]) - _road_load(p, v, grade)


@njit(cache=True)
def _terminal_speed(p, kind, voc, grade):
    """Top speed under sustained full demand: root of the steady force balance (bisection)."""
    if _net_full_force_n(p, kind, voc, grade, 0.0) <= 0.0:
        return 0.0
    v_lo, v_hi = 0.0, p[WMAX] * p[RW] / p[RG]
    for _ in range(60):
        v_mid = 0.5 * (v_lo + v_hi)
        if _net_full_force_n(p, kind, voc, grade, v_mid) > 0.0:
            v_lo = v_mid
        else:
            v_hi = v_mid
    return 0.5 * (v_lo + v_hi)


@njit(cache=True)
def _simulate_one(p, kind, ref, dt, grade, v0, full_demand, soc_pts, ocv_pts, out, trace, stride):
    """Advance one design over the reference trace; fill `out` (and `trace`); return a code."""
    k_g = p[RG] / p[RW]
    m_eff = p[M_KG] + p[J_ROT] * k_g * k_g
    cap_as = p[CAP_AH] * 3600.0 * p[NP]
    r_pack = p[NS] * p[RCELL] / p[NP]
    roll_n = p[M_KG] * p[G] * p[CRR] * math.cos(grade)
    grade_n = p[M_KG] * p[G] * math.sin(grade)
    v, soc, integ, e_prev = v0, p[SOC0], 0.0, ref[0] - v0
    out[:] = 0.0
    out[O_KE0] = 0.5 * m_eff * v0 * v0
    out[O_V10] = math.nan
    out[O_T100] = math.nan
    out[O_VMAXR] = v0
    n = ref.shape[0] - 1
    code = 0
    voc = open_circuit_v(soc, p[NS], soc_pts, ocv_pts)
    for k in range(n):
        voc = open_circuit_v(soc, p[NS], soc_pts, ocv_pts)
        wm = k_g * v
        t_drive, t_regen = _limits(p, kind, wm, voc)
        fade = min(v / p[V_REGEN], 1.0) if p[V_REGEN] > 0.0 else 1.0
        t_regen *= fade
        drag_nm = p[B_VISC] * wm
        err = ref[k] - v
        if full_demand:
            t_em = t_drive
            f_fb = 0.0
        else:
            a_cmd = p[KP] * err + p[KI] * integ + p[KD] * (err - e_prev) / dt
            a_cmd = max(a_cmd, -p[BRAKE_MAX])
            f_dem = m_eff * a_cmd
            t_req = shaft_torque_nm(f_dem, k_g, p[ETA_G]) + drag_nm
            t_em = min(max(t_req, -t_regen), t_drive)
            f_motor = wheel_force_n(t_em - drag_nm, k_g, p[ETA_G])
            f_fb = min(f_dem - f_motor, 0.0)
            saturated_hi = t_req > t_drive and err > 0.0
            saturated_lo = a_cmd <= -p[BRAKE_MAX] and err < 0.0
            if not (saturated_hi or saturated_lo):
                integ += err * dt
        e_prev = err
        f_motor = wheel_force_n(t_em - drag_nm, k_g, p[ETA_G])
        f_res = _road_load(p, v, grade)
        v_new = v + dt * (f_motor + f_fb - f_res) / m_eff
        if v_new < 0.0:
            # Standstill: brakes and static friction hold the car; book the held force as brake.
            v_new = 0.0
        f_other = m_eff * (v_new - v) / dt - f_motor  # = f_fb - f_res as actually applied
        v_mid = 0.5 * (v + v_new)
        wm_mid = k_g * v_mid
        # Electrical side at the step's mean speed (exact energy bookkeeping).
        p_shaft = (t_em - drag_nm) * wm_mid
        p_wheel = f_motor * v_mid
        p_motor = electric_power_w(kind, t_em, wm_mid, p[EMF], p[R_PH])
        p_term = battery_power_w(p_motor, p[ETA_INV])
        current = current_for_power_a(p_term, voc, r_pack)
        if not math.isfinite(current):
            code = FAIL_POWER
            break
        soc -= current * dt / cap_as
        # Energy accounts.
        aero_n = f_res - roll_n - grade_n
        out[O_ECHEM] += voc * current * dt
        out[O_EINT] += current * current * r_pack * dt
        out[O_ETERM] += p_term * dt
        out[O_EINV] += (p_term - p_motor) * dt
        out[O_ECU] += (p_motor - t_em * wm_mid) * dt
        out[O_EVISC] += drag_nm * wm_mid * dt
        out[O_EGEAR] += (p_shaft - p_wheel) * dt
        out[O_EWPOS] += max(p_wheel, 0.0) * dt
        out[O_EROLL] += roll_n * v_mid * dt
        out[O_EAERO] += aero_n * v_mid * dt
        out[O_EGRADE] += grade_n * v_mid * dt
        out[O_EBRAKE] += -(f_other + f_res) * v_mid * dt
        out[O_DIST] += v_mid * dt
        out[O_PPEAK] = max(out[O_PPEAK], p_term)
        out[O_MAXERR] = max(out[O_MAXERR], abs(err))
        out[O_SSE] += err * err
        out[O_NERR] += 1.0
        t0 = k * dt
        if t0 < 10.0 <= t0 + dt:
            out[O_V10] = v + (v_new - v) * (10.0 - t0) / dt
        if math.isnan(out[O_T100]) and v < KMH_100 <= v_new:
            out[O_T100] = t0 + dt * (KMH_100 - v) / (v_new - v)
        if trace.shape[0] > 0 and k % stride == 0:
            j = k // stride
            trace[j, 0] = ref[k]
            trace[j, 1] = v
            trace[j, 2] = soc
            trace[j, 3] = current
            trace[j, 4] = p_term
            trace[j, 5] = t_em
            trace[j, 6] = wm
        v = v_new
        out[O_VMAXR] = max(out[O_VMAXR], v)
        if not (math.isfinite(v) and math.isfinite(soc)):
            code = FAIL_NONFINITE
            break
        if soc <= 0.0:
            code = FAIL_DEPLETED
            break
    err = ref[n] - v
    out[O_MAXERR] = max(out[O_MAXERR], abs(err))
    out[O_SSE] += err * err
    out[O_NERR] += 1.0
    out[O_SOC] = soc
    out[O_KE1] = 0.5 * m_eff * v * v
    if full_demand:
        out[O_VTERM] = _terminal_speed(p, kind, voc, grade)
    return code


@njit(cache=True, parallel=True)
def simulate_batch(params, kind, ref, dt, grade, v0, full_demand, soc_pts, ocv_pts, n_trace,
                   stride):
    """Simulate every row of `params` over `ref` (sampled every dt) in parallel.

    Returns (outputs[N, len(OUTPUTS)], codes[N], traces[N or 0, n_trace, len(TRACES)]).
    """
    n = params.shape[0]
    out = np.zeros((n, len(OUTPUTS)))
    codes = np.zeros(n, dtype=np.int64)
    traces = np.full((n if n_trace > 0 else 0, n_trace, len(TRACES)), np.nan)
    empty = np.zeros((0, len(TRACES)))
    for i in prange(n):
        tr = traces[i] if n_trace > 0 else empty
        codes[i] = _simulate_one(params[i], kind, ref, dt, grade, v0, full_demand, soc_pts,
                                 ocv_pts, out[i], tr, stride)
    return out, codes, traces
