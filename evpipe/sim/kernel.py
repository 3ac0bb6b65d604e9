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
    ocv_segment,
    ocv_slopes,
    open_circuit_v,
)
from evpipe.components.motor import copper_coeff, drive_torque_max_nm, regen_torque_max_nm
from evpipe.components.transmission import wheel_force_n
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


@njit(cache=True, error_model="numpy", inline="always")
def state_failure(v, soc):
    """Failure code of the state after a step: diverged, battery empty, or 0 while it is fine."""
    if not (math.isfinite(v) and math.isfinite(soc)):
        return FAIL_NONFINITE
    if soc <= 0.0:
        return FAIL_DEPLETED
    return 0

# A state counts as settled when the controller is frozen and the speed changes by less than
# STEADY_UP_MPS2 up or STEADY_DOWN_MPS2 down (the slow fade of a power limit as the SoC falls).
STEADY_UP_MPS2, STEADY_DOWN_MPS2 = 1e-6, 1e-3
STEADY_STEPS = 20  # ... for this many steps in a row (a limit cycle at an envelope is not settled)
STEADY_ERR = 1e-7  # m/s: a tracking error this small leaves the PID integrator frozen
SKIP_SOC = 0.002  # largest SoC change advanced in one closed-form step
NEVER = 1 << 62  # steady_from that disables the closed-form advance
NG = 24  # motor-speed cells of the envelope bounds
SOC_BAND = 0.05  # SoC half-width over which the envelope bounds hold


@njit(cache=True, error_model="numpy")
def drive_limit_nm(p, kind, wm, voc):
    """Drive torque envelope [N.m] at motor speed wm and pack OCV voc."""
    ns, npar, rcell = p[NS], p[NP], p[RCELL]
    r_pack = ns * rcell / npar
    i_dis = discharge_limit_a(voc, ns, npar, rcell, p[ICELL_MAX], p[VCELL_MIN])
    p_elec_max = p[ETA_INV] * (voc - i_dis * r_pack) * i_dis
    x = p[POLES] * wm * (p[L_PH] - p[M_PH])
    v_avail = p[MOD_MAX] * voc / 2.0
    return drive_torque_max_nm(kind, wm, v_avail, p_elec_max, p[PMAX], p[CMAX], p[WMAX],
                               p[WBAND], p[EMF], p[R_PH], x, p[IPH_MAX])


@njit(cache=True, error_model="numpy")
def regen_limit_nm(p, kind, wm, voc):
    """Regen torque envelope [N.m, magnitude] at motor speed wm and pack OCV voc."""
    ns, npar, rcell = p[NS], p[NP], p[RCELL]
    r_pack = ns * rcell / npar
    i_chg = charge_limit_a(voc, ns, npar, rcell, p[ICELL_CHG], p[VCELL_MAX])
    p_elec_chg = (voc + i_chg * r_pack) * i_chg / p[ETA_INV]
    x = p[POLES] * wm * (p[L_PH] - p[M_PH])
    return regen_torque_max_nm(kind, wm, p_elec_chg, p[PMAX], p[CMAX], p[EMF], p[R_PH], x,
                               p[IPH_MAX])


@njit(cache=True, error_model="numpy")
def envelope_bounds(p, kind, soc_lo, soc_hi, soc_pts, ocv_pts, ocv_k, drive, regen):
    """Lower bounds of the drive and regen envelopes on the motor-speed cells of [0, wmax].

    Cell i is (i - 1, i] * wmax / NG. The drive envelope falls with speed and rises with the OCV;
    the regen one is rising-then-falling in the OCV and falling with speed or (phasor reading)
    rising-then-falling in it. So the drive value at the cell's top speed, and the regen values at
    both ends of the cell, at the ends of the SoC range, bound the envelopes for any speed in the
    cell and SoC in range. A demand inside the bound needs no envelope evaluation; the margin
    absorbs round-off.
    """
    voc_lo = open_circuit_v(soc_lo, p[NS], soc_pts, ocv_pts, ocv_k, ocv_segment(soc_lo, soc_pts, 0))
    voc_hi = open_circuit_v(soc_hi, p[NS], soc_pts, ocv_pts, ocv_k, ocv_segment(soc_hi, soc_pts, 0))
    dw = p[WMAX] / NG
    regen_prev = 0.0
    for i in range(NG + 1):
        w = i * dw
        drive[i] = drive_limit_nm(p, kind, w, voc_lo) * (1.0 - 1e-9)
        regen_top = min(regen_limit_nm(p, kind, w, voc_lo), regen_limit_nm(p, kind, w, voc_hi))
        regen[i] = (regen_top if i == 0 else min(regen_top, regen_prev)) * (1.0 - 1e-9)
        regen_prev = regen_top


@njit(cache=True, error_model="numpy")
def _road_load(p, v, grade):
    return road_load_n(v, p[M_KG], p[CRR], grade, p[RHO], p[AREA], p[CD], p[G])


@njit(cache=True, error_model="numpy")
def _net_full_force_n(p, kind, voc, grade, v):
    """Tractive force at full demand minus road load, at speed v [N]."""
    k_g = p[RG] / p[RW]
    wm = k_g * v
    t_drive = drive_limit_nm(p, kind, wm, voc)
    return wheel_force_n(t_drive - p[B_VISC] * wm, k_g, p[ETA_G]) - _road_load(p, v, grade)


@njit(cache=True, error_model="numpy")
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


@njit(cache=True, error_model="numpy", inline="always")
def _drive_step_nm(kind, wm, v_avail, p_elec_max, pmax, cmax, wmax, band, emf, r, poles, l_net,
                   t_iph, k_cu, two_k, inv_two_k):
    """`drive_limit_nm` inlined, with the design's constants hoisted (bit-identical results)."""
    t = cmax
    # A limit that surely lies above the running minimum t cannot change it: skip its division.
    # (The test is conservative, so the result is bit-identical to evaluating every limit.)
    if wm > 1e-9 and cmax * wm * (1.0 + 1e-12) > pmax:
        t = min(t, pmax / wm)
    # _torque_for_power: the root T of k T^2 + wm T = p_elec_max. If k t1^2 + wm t1 < p for
    # t1 = t (1 + 1e-9) + 1e-12 wm / (2k), the root exceeds t1, and the computed root (error
    # below 5e-16 (2 T + wm / (2k))) still exceeds t.
    if p_elec_max <= 0.0:
        t = min(t, 0.0)
    elif k_cu > 0.0:
        t1 = t * (1.0 + 1e-9) + 1e-12 * wm * inv_two_k
        if (k_cu * t1 + wm) * t1 > p_elec_max * (1.0 - 1e-12):
            t = min(t, (-wm + math.sqrt(wm * wm + 4.0 * k_cu * p_elec_max)) / two_k)
    elif wm > 1e-9 and t * wm * (1.0 + 1e-12) > p_elec_max:
        t = min(t, p_elec_max / wm)
    x = poles * wm * l_net
    if kind == 0:
        # _voltage_torque_foc: the current i of |E + (R + jX) i| = v_avail is at least
        # (v_avail - e) / (R + |X|). Skip it when 1.5 emf times that bound clears t by 1e-9 and the
        # closed form is well conditioned there (relative error below 1e-11): i z2 >= 1e-3 e R
        # and v_avail - e >= 1e-3 v_avail.
        e = emf * wm
        t = min(t, t_iph)
        if e >= v_avail:
            t = 0.0
        else:
            dv = v_avail - e
            rx = r + abs(x)
            z2 = r * r + x * x
            sure = (1.5 * emf * dv >= t * rx * (1.0 + 1e-9) and z2 * dv >= 1e-3 * e * r * rx
                    and dv >= 1e-3 * v_avail)
            if z2 > 0.0 and not sure:
                i = (-e * r + math.sqrt(e * e * r * r - z2 * (e * e - v_avail * v_avail))) / z2
                t = min(t, 1.5 * emf * i)
    elif wm > 1e-9:
        z2 = r * r + x * x
        num = 1.5 * v_avail * (v_avail - emf * wm) * r
        if z2 > 0.0 and num < t * z2 * wm * (1.0 + 1e-12):
            t = min(t, max(num / z2, 0.0) / wm)
    if wmax - wm >= band:  # then (wmax - wm) / band >= 1 exactly: no speed taper
        return max(t, 0.0)
    return max(t, 0.0) * min(max((wmax - wm) / band, 0.0), 1.0)


@njit(cache=True, error_model="numpy")
def _simulate_one(p, kind, ref, dt, grade, v0, full_demand, soc_pts, ocv_pts, ocv_k, out, trace,
                  stride, steady_from):
    """Advance one design over the reference trace; fill `out` (and `trace`); return a code.

    From step `steady_from` on (the reference is constant from there; NEVER disables it), a state
    settled for STEADY_STEPS steps (speed and controller frozen) is advanced in closed form: every
    power stays constant, the SoC moves at the current of its midpoint OCV, in chunks of SKIP_SOC.

    Everything constant per design is computed once here and the drive envelope is inlined
    (`_drive_step_nm`). Every division of the original is kept as a division: replacing one by a
    reciprocal product moves results by round-off, and designs chattering at their envelope
    amplify that to 1e-3 (measured), so the step stays bit-identical instead.
    """
    k_g = p[RG] / p[RW]
    m_eff = p[M_KG] + p[J_ROT] * k_g * k_g
    cap_as = p[CAP_AH] * 3600.0 * p[NP]
    ns, npar, rcell = p[NS], p[NP], p[RCELL]
    r_pack = ns * rcell / npar
    roll_n = p[M_KG] * p[G] * p[CRR] * math.cos(grade)
    grade_n = p[M_KG] * p[G] * math.sin(grade)
    f_static = p[M_KG] * p[G] * (p[CRR] * math.cos(grade) + math.sin(grade))
    aero_k = 0.5 * p[RHO] * p[AREA] * p[CD]
    eta_g, eta_inv, b_visc = p[ETA_G], p[ETA_INV], p[B_VISC]
    kge = k_g * eta_g
    kp, ki, kd, brake_max = p[KP], p[KI], p[KD], p[BRAKE_MAX]
    has_kd = kd != 0.0
    fades = p[V_REGEN] > 0.0
    v_regen = p[V_REGEN]
    # Drive envelope constants.
    i_cell_max_pack, v_min_pack = npar * p[ICELL_MAX], ns * p[VCELL_MIN]
    mod_half = p[MOD_MAX] * 0.5
    pmax, cmax, wmax, band = p[PMAX], p[CMAX], p[WMAX], p[WBAND]
    emf, r_ph, poles, l_net = p[EMF], p[R_PH], p[POLES], p[L_PH] - p[M_PH]
    t_iph = 1.5 * emf * p[IPH_MAX]
    k_cu = copper_coeff(kind, emf, r_ph)
    two_k = 2.0 * k_cu
    inv_two_k = 1.0 / two_k if k_cu > 0.0 else 0.0  # certificates only
    want_trace = trace.shape[0] > 0
    v, soc, integ, e_prev = v0, p[SOC0], 0.0, ref[0] - v0
    # Accumulators live in registers (locals), written to `out` once at the end.
    e_chem = e_int = e_term = e_inv = e_cu = e_visc = e_gear = e_wpos = 0.0
    e_roll = e_aero = e_grade = e_brake = dist = p_peak = max_err = sse = n_err = 0.0
    v10 = t100 = math.nan
    v_max = v0
    n = ref.shape[0] - 1
    code = 0
    j = ocv_segment(soc, soc_pts, 0)
    voc = open_circuit_v(soc, ns, soc_pts, ocv_pts, ocv_k, j)
    drive_lb, regen_lb = np.empty(NG + 1), np.empty(NG + 1)
    inv_dw = NG / wmax
    soc_lo, soc_hi = 1.0, 0.0  # empty range: the bounds are built at the first step
    k, calm = 0, 0
    while k < n:
        j = ocv_segment(soc, soc_pts, j)
        voc = open_circuit_v(soc, ns, soc_pts, ocv_pts, ocv_k, j)
        if not soc_lo <= soc <= soc_hi:
            soc_lo, soc_hi = max(soc - SOC_BAND, 0.0), min(soc + SOC_BAND, 1.0)
            envelope_bounds(p, kind, soc_lo, soc_hi, soc_pts, ocv_pts, ocv_k, drive_lb, regen_lb)
        wm = k_g * v
        cell = min(int(wm * inv_dw) + 1, NG)
        drag_nm = b_visc * wm
        err = ref[k] - v
        if full_demand:
            i_dis = i_cell_max_pack
            if r_pack > 0.0:
                i_dis = min(i_dis, max(voc - v_min_pack, 0.0) / r_pack)
            t_em = _drive_step_nm(kind, wm, mod_half * voc,
                                  eta_inv * (voc - i_dis * r_pack) * i_dis, pmax, cmax, wmax,
                                  band, emf, r_ph, poles, l_net, t_iph, k_cu, two_k, inv_two_k)
            f_fb = 0.0
            frozen = True
        else:
            # kd = 0: the derivative term is a signed zero, 0 * (err - e_prev); skip the division.
            d_term = kd * (err - e_prev) / dt if has_kd else 0.0 * (err - e_prev)
            a_cmd = kp * err + ki * integ + d_term
            a_cmd = max(a_cmd, -brake_max)
            f_dem = m_eff * a_cmd
            t_req = (f_dem / kge if f_dem >= 0.0 else f_dem * eta_g / k_g) + drag_nm
            # Only the envelope on the side of the demand can bind: evaluate just that one.
            saturated_hi = False
            t_em = t_req
            if t_req > drive_lb[cell]:
                i_dis = i_cell_max_pack
                if r_pack > 0.0:
                    i_dis = min(i_dis, max(voc - v_min_pack, 0.0) / r_pack)
                t_drive = _drive_step_nm(kind, wm, mod_half * voc,
                                         eta_inv * (voc - i_dis * r_pack) * i_dis, pmax, cmax,
                                         wmax, band, emf, r_ph, poles, l_net, t_iph, k_cu, two_k,
                                         inv_two_k)
                t_em = min(t_req, t_drive)
                saturated_hi = t_req > t_drive and err > 0.0
            elif t_req < 0.0:
                fade = min(v / v_regen, 1.0) if fades else 1.0
                if -t_req > regen_lb[cell] * fade:
                    t_em = max(t_req, -regen_limit_nm(p, kind, wm, voc) * fade)
            t_net = t_em - drag_nm
            f_motor = t_net * k_g * eta_g if t_net >= 0.0 else t_net * k_g / eta_g
            f_fb = min(f_dem - f_motor, 0.0)
            saturated_lo = a_cmd <= -brake_max and err < 0.0
            if not (saturated_hi or saturated_lo):
                integ += err * dt
            frozen = saturated_hi or saturated_lo or abs(err) <= STEADY_ERR
        e_prev = err
        t_net = t_em - drag_nm
        f_motor = t_net * k_g * eta_g if t_net >= 0.0 else t_net * k_g / eta_g
        f_res = f_static + aero_k * v * v
        v_new = v + dt * (f_motor + f_fb - f_res) / m_eff
        if v_new < 0.0:
            # Standstill: brakes and static friction hold the car; book the held force as brake.
            v_new = 0.0
        f_other = m_eff * (v_new - v) / dt - f_motor  # = f_fb - f_res as actually applied
        v_mid = 0.5 * (v + v_new)
        wm_mid = k_g * v_mid
        # Electrical side at the step's mean speed (exact energy bookkeeping).
        p_shaft = t_net * wm_mid
        p_wheel = f_motor * v_mid
        p_motor = t_em * wm_mid + k_cu * t_em * t_em
        p_term = p_motor / eta_inv if p_motor >= 0.0 else p_motor * eta_inv
        current = current_for_power_a(p_term, voc, r_pack)
        if not math.isfinite(current):
            code = FAIL_POWER
            break
        h, steps = dt, 1
        settled = frozen and -STEADY_DOWN_MPS2 * dt <= v_new - v <= STEADY_UP_MPS2 * dt
        calm = calm + 1 if settled else 0
        if k >= steady_from and calm >= STEADY_STEPS and not want_trace:
            steps = _steady_steps(n - k, current, dt, cap_as)
            h = steps * dt
            soc_mid = soc - 0.5 * h * current / cap_as
            voc = open_circuit_v(soc_mid, ns, soc_pts, ocv_pts, ocv_k,
                                 ocv_segment(soc_mid, soc_pts, j))
            current = current_for_power_a(p_term, voc, r_pack)
        soc -= current * h / cap_as
        # Energy accounts.
        aero_n = f_res - roll_n - grade_n
        e_chem += voc * current * h
        e_int += current * current * r_pack * h
        e_term += p_term * h
        e_inv += (p_term - p_motor) * h
        e_cu += (p_motor - t_em * wm_mid) * h
        e_visc += drag_nm * wm_mid * h
        e_gear += (p_shaft - p_wheel) * h
        e_wpos += max(p_wheel, 0.0) * h
        e_roll += roll_n * v_mid * h
        e_aero += aero_n * v_mid * h
        e_grade += grade_n * v_mid * h
        e_brake += -(f_other + f_res) * v_mid * h
        dist += v_mid * h
        p_peak = max(p_peak, p_term)
        max_err = max(max_err, abs(err))
        sse += err * err * steps
        n_err += steps
        t0 = k * dt
        if t0 < 10.0 <= t0 + h:
            v10 = v + (v_new - v) * (10.0 - t0) / dt
        if math.isnan(t100) and v < KMH_100 <= v_new:
            t100 = t0 + dt * (KMH_100 - v) / (v_new - v)
        if want_trace and k % stride == 0:
            row = k // stride
            trace[row, 0] = ref[k]
            trace[row, 1] = v
            trace[row, 2] = soc
            trace[row, 3] = current
            trace[row, 4] = p_term
            trace[row, 5] = t_em
            trace[row, 6] = wm
        v = v_new
        v_max = max(v_max, v)
        code = state_failure(v, soc)
        if code:
            break
        k += steps
    err = ref[n] - v
    out[:] = 0.0
    out[O_DIST], out[O_MAXERR], out[O_SSE], out[O_NERR] = dist, max(max_err, abs(err)), \
        sse + err * err, n_err + 1.0
    out[O_SOC], out[O_ETERM], out[O_EWPOS], out[O_PPEAK] = soc, e_term, e_wpos, p_peak
    out[O_VMAXR], out[O_V10], out[O_T100] = v_max, v10, t100
    out[O_ECHEM], out[O_EINT], out[O_EINV], out[O_ECU] = e_chem, e_int, e_inv, e_cu
    out[O_EVISC], out[O_EGEAR], out[O_EROLL], out[O_EAERO] = e_visc, e_gear, e_roll, e_aero
    out[O_EGRADE], out[O_EBRAKE] = e_grade, e_brake
    out[O_KE0], out[O_KE1] = 0.5 * m_eff * v0 * v0, 0.5 * m_eff * v * v
    if full_demand:
        out[O_VTERM] = _terminal_speed(p, kind, voc, grade)
    return code


@njit(cache=True, error_model="numpy")
def _steady_steps(remaining, current, dt, cap_as):
    """Steps a settled state may be advanced at once: the rest, or SKIP_SOC of charge."""
    if current > 0.0:
        return max(min(remaining, int(SKIP_SOC * cap_as / (current * dt))), 1)
    return remaining


@njit(cache=True, parallel=True, error_model="numpy")
def simulate_batch(params, kind, ref, dt, grade, v0, full_demand, soc_pts, ocv_pts, n_trace,
                   stride, steady_from=NEVER):
    """Simulate every row of `params` over `ref` (sampled every dt) in parallel.

    `steady_from`: first step from which a settled state may be advanced in closed form (the
    fast path); the default keeps the reference forward simulation step by step.

    Returns (outputs[N, len(OUTPUTS)], codes[N], traces[N or 0, n_trace, len(TRACES)]).
    """
    n = params.shape[0]
    out = np.zeros((n, len(OUTPUTS)))
    codes = np.zeros(n, dtype=np.int64)
    traces = np.full((n if n_trace > 0 else 0, n_trace, len(TRACES)), np.nan)
    empty = np.zeros((0, len(TRACES)))
    ocv_k = ocv_slopes(soc_pts, ocv_pts)
    for i in prange(n):
        tr = traces[i] if n_trace > 0 else empty
        codes[i] = _simulate_one(params[i], kind, ref, dt, grade, v0, full_demand, soc_pts,
                                 ocv_pts, ocv_k, out[i], tr, stride, steady_from)
    return out, codes, traces
