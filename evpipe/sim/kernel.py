"""The forward-facing, fixed-step simulation kernel: N designs over one speed trace.

Free of I/O and of Python work per step. Designs run in groups of W in lock-step: the loop over
a group's designs is innermost and free of loops, calls and indirect loads, so LLVM vectorises
it (several designs per SIMD instruction). All per-design numbers of a group live in one flat
buffer `S`, variable X of lane l at `S[X + l]` (X a multiple of W): one array with constant
offsets is what lets LLVM prove the lanes independent. Constants the step would divide by are
stored as reciprocals. What cannot vectorise runs in short scalar loops, only when needed:
moving a design to its next OCV table segment, advancing a settled design in closed form (fast
path) and recording traces.

Each step: the PID demand, the motor envelope at the present speed, the torque and force split,
the speed update, then the electrical side at the step's mean speed, so that every energy flow
is accounted for exactly (see `ENERGY_TERMS`). A step at standstill with nothing demanded changes
nothing; when every design of a group is in such a step on a zero reference, the group jumps to
the next non-zero reference sample (exact: the skipped steps would add zeros).
"""

import math

import numpy as np
from numba import njit, prange

from evpipe.components.battery import (
    PackConsts,
    charge_limit_a,
    current_for_power_a,
    discharge_limit_a,
    ocv_segment,
    ocv_slopes,
    pack_consts,
)
from evpipe.components.motor import (
    MotorConsts,
    drive_torque_max_nm,
    motor_consts,
    regen_torque_max_nm,
)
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

# Scalar results per design, accumulated inside the loop (no traces needed). v10_mps and
# t_100kmh_s are recorded under full demand only (the acceleration test); NaN otherwise.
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

# A state counts as settled when the controller is frozen and the speed changes by less than
# STEADY_UP_MPS2 up or STEADY_DOWN_MPS2 down (the slow fade of a power limit as the SoC falls).
STEADY_UP_MPS2, STEADY_DOWN_MPS2 = 1e-6, 1e-3
STEADY_STEPS = 20  # ... for this many steps in a row (a limit cycle at an envelope is not settled)
STEADY_ERR = 1e-7  # m/s: a tracking error this small leaves the PID integrator frozen
SKIP_SOC = 0.002  # largest SoC change advanced in one closed-form step
NEVER = 1 << 62  # steady_from that disables the closed-form advance


@njit(cache=True, error_model="numpy", inline="always")
def motor_of(p, kind):
    """The `MotorConsts` of a parameter row."""
    return motor_consts(kind, p[PMAX], p[CMAX], p[WMAX], p[WBAND], p[EMF], p[R_PH], p[POLES],
                        p[L_PH] - p[M_PH], p[IPH_MAX])


@njit(cache=True, error_model="numpy", inline="always")
def pack_of(p):
    """The `PackConsts` of a parameter row."""
    return pack_consts(p[NS], p[NP], p[RCELL], p[ICELL_MAX], p[ICELL_CHG], p[VCELL_MIN],
                       p[VCELL_MAX])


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
    return drive_nm(motor_of(p, kind), pack_of(p), p[ETA_INV], p[MOD_MAX], wm, voc)


@njit(cache=True, error_model="numpy")
def regen_limit_nm(p, kind, wm, voc):
    """Regen torque envelope [N.m, magnitude] of a parameter row."""
    return regen_nm(motor_of(p, kind), pack_of(p), 1.0 / p[ETA_INV], wm, voc)


@njit(cache=True, error_model="numpy")
def road_load_of(p, v, grade):
    return road_load_n(v, p[M_KG], p[CRR], grade, p[RHO], p[AREA], p[CD], p[G])


@njit(cache=True, error_model="numpy")
def _net_full_force_n(p, kind, voc, grade, v):
    """Tractive force at full demand minus road load, at speed v [N]."""
    k_g = p[RG] / p[RW]
    wm = k_g * v
    t_drive = drive_limit_nm(p, kind, wm, voc)
    return wheel_force_n(t_drive - p[B_VISC] * wm, k_g, p[ETA_G]) - road_load_of(p, v, grade)


@njit(cache=True, error_model="numpy")
def terminal_speed_mps(p, kind, voc, grade):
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
def state_failure(v, soc):
    """Failure code of the state after a step: diverged, battery empty, or 0 while it is fine.

    Without branches: a chain of returns becomes a switch, which stops the vectoriser.
    """
    finite = math.isfinite(v) and math.isfinite(soc)
    return FAIL_NONFINITE * (not finite) + FAIL_DEPLETED * (finite and soc <= 0.0)


W = 16  # designs per group
# The per-lane variables of S: design constants (reciprocals where the step divides), state,
# accumulators, the step-crossing records of V10 and t_0-100, and the last step (for traces).
LANE_VARS = (
    "k_g", "kge", "inv_kge", "eta_per_kg", "kg_per_eta", "m_eff", "inv_m_eff", "inv_cap",
    "f_static", "roll_n", "grade_n", "aero_k", "eta_inv", "inv_eta_inv", "mod_max", "b_visc",
    "kp", "ki", "kd", "brake_max", "inv_v_regen", "ns",
    "pmax", "cmax", "wmax", "inv_band", "emf", "r_ph", "x_per_wm", "t_iph", "k_cu", "inv_2k",
    "r_pack", "inv_r_pack", "inv_2r", "i_dis_max", "v_min", "i_chg_max", "v_max",
    "v", "soc", "integ", "e_prev", "calm", "live", "code", "k", "seg_lo", "seg_hi",
    "seg_slope", "seg_pt", "seg_ocv", "seg_j", "voc",
    "dist", "max_err", "sse", "n_err", "e_term", "e_wpos", "p_peak", "v_max_reached",
    "e_chem", "e_int", "e_inv", "e_cu", "e_visc", "e_gear", "e_roll", "e_aero", "e_grade",
    "e_brake",
    "v10_at", "v10_v0", "v10_v1", "t100_at", "t100_v0", "t100_v1",
    "tr_v", "tr_current", "tr_p_term", "tr_t_em", "tr_wm", "did",
)
(KG, KGE, INVKGE, ETAPERKG, KGPERETA, MEFF, INVMEFF, INVCAP, FSTAT, ROLLN, GRADEN, AEROK,
 ETAINV, INVETAINV, MODMAX, BVISC, LKP, LKI, LKD, BRAKE, INVVREGEN, LNS,
 LPMAX, LCMAX, LWMAX, INVBAND, LEMF, LRPH, XPERWM, TIPH, KCU, INV2K,
 RPACK, INVRPACK, INV2R, IDISMAX, VMIN, ICHGMAX, VMAXPACK,
 V, SOC, INTEG, EPREV, CALM, LIVE, CODE, KL, SEGLO, SEGHI, SEGSLOPE, SEGPT, SEGOCV, SEGJ, VOC,
 DIST, MAXERR, SSE, NERR, ETERM, EWPOS, PPEAK, VMAXR, ECHEM, EINT, EINV, ECU, EVISC, EGEAR,
 EROLL, EAERO, EGRADE, EBRAKE,
 V10AT, V10V0, V10V1, T100AT, T100V0, T100V1,
 TRV, TRCUR, TRPTERM, TRTEM, TRWM, DID) = (i * W for i in range(len(LANE_VARS)))


@njit(cache=True, error_model="numpy", inline="always")
def _lane_motor(S, l, kind):
    return MotorConsts(kind, S[LPMAX + l], S[LCMAX + l], S[LWMAX + l], S[INVBAND + l],
                       S[LEMF + l], S[LRPH + l], S[XPERWM + l], S[TIPH + l], S[KCU + l],
                       S[INV2K + l])


@njit(cache=True, error_model="numpy", inline="always")
def _lane_pack(S, l):
    return PackConsts(S[RPACK + l], S[INVRPACK + l], S[INV2R + l], S[IDISMAX + l], S[VMIN + l],
                      S[ICHGMAX + l], S[VMAXPACK + l])


@njit(cache=True, error_model="numpy", inline="always")
def _advance(S, lo, hi, kind, full_demand, k, ref_k, ref_tail, dt, inv_dt, steady_from, n,
             chunks):
    """One step of every live lane (the vectorised loop); count live, inert and off lanes.

    A lane is at its own step KL: ahead of k only once it advanced in closed form, which it may
    from `steady_from` on, where the reference is `ref_tail`. A lane settled there advances by as
    many steps as move its SoC by SKIP_SOC (the rest when it draws no current), at the current
    of the chunk's midpoint OCV, when that midpoint lies on the lane's OCV segment (one step
    otherwise). Inert: out, or stood still through its step with no torque, no error and no
    demand left. Off: left its OCV segment, or deferred (the caller moves it on). Lanes lo..hi-1.

    `chunks` is a constant in each caller below. Without it (the vectorised loop), a lane
    settled on the tail is deferred: not committed, left for the caller to advance in closed
    form one lane at a time. Computed in every lane, the closed form would cost a third of
    every step.
    """
    n_live = n_inert = n_off = 0
    for l in range(lo, hi):
        live = S[LIVE + l] > 0.0
        kl = S[KL + l]
        tail = kl >= steady_from
        err_ref = ref_tail if tail else ref_k
        m, pc = _lane_motor(S, l, kind), _lane_pack(S, l)
        k_g, eta_inv, inv_eta_inv = S[KG + l], S[ETAINV + l], S[INVETAINV + l]
        kge, kg_per_eta, inv_kge, eta_per_kg = S[KGE + l], S[KGPERETA + l], S[INVKGE + l], \
            S[ETAPERKG + l]
        v, soc, integ, e_prev = S[V + l], S[SOC + l], S[INTEG + l], S[EPREV + l]
        seg_slope, seg_pt, seg_ocv = S[SEGSLOPE + l], S[SEGPT + l], S[SEGOCV + l]
        voc = S[LNS + l] * (seg_slope * (soc - seg_pt) + seg_ocv)
        wm = k_g * v
        drag_nm = S[BVISC + l] * wm
        err = err_ref - v
        t_drive = drive_nm(m, pc, eta_inv, S[MODMAX + l], wm, voc)
        if full_demand:
            t_em = t_drive
            f_fb = 0.0
            frozen = True
        else:
            kd = S[LKD + l]
            d_term = kd * (err - e_prev) * inv_dt if kd != 0.0 else 0.0 * (err - e_prev)
            a_cmd = max(S[LKP + l] * err + S[LKI + l] * integ + d_term, -S[BRAKE + l])
            f_dem = S[MEFF + l] * a_cmd
            t_req = f_dem * (inv_kge if f_dem >= 0.0 else eta_per_kg) + drag_nm
            inv_vr = S[INVVREGEN + l]
            fade = min(v * inv_vr, 1.0) if inv_vr < math.inf else 1.0
            t_regen = regen_nm(m, pc, inv_eta_inv, wm, voc)
            t_em = min(t_req, t_drive) if t_req >= 0.0 else max(t_req, -t_regen * fade)
            saturated_hi = t_req > t_drive and err > 0.0
            saturated_lo = a_cmd <= -S[BRAKE + l] and err < 0.0
            t_net = t_em - drag_nm
            f_motor = t_net * (kge if t_net >= 0.0 else kg_per_eta)
            f_fb = min(f_dem - f_motor, 0.0)
            if not (saturated_hi or saturated_lo):
                integ += err * dt
            frozen = saturated_hi or saturated_lo or abs(err) <= STEADY_ERR
        t_net = t_em - drag_nm
        f_motor = t_net * (kge if t_net >= 0.0 else kg_per_eta)
        f_res = S[FSTAT + l] + S[AEROK + l] * v * v
        v_new = v + dt * (f_motor + f_fb - f_res) * S[INVMEFF + l]
        if v_new < 0.0:  # standstill: brakes and static friction hold the car
            v_new = 0.0
        f_other = S[MEFF + l] * (v_new - v) * inv_dt - f_motor  # = f_fb - f_res as applied
        v_mid = 0.5 * (v + v_new)
        wm_mid = k_g * v_mid
        p_shaft = t_net * wm_mid
        p_wheel = f_motor * v_mid
        p_motor = t_em * wm_mid + m.k * t_em * t_em
        p_term = p_motor * (inv_eta_inv if p_motor >= 0.0 else eta_inv)
        current = current_for_power_a(pc, p_term, voc)
        settled = frozen and -STEADY_DOWN_MPS2 * dt <= v_new - v <= STEADY_UP_MPS2 * dt
        calm = S[CALM + l] + 1.0 if settled else 0.0
        steps = 1.0
        inv_cap = S[INVCAP + l]
        settled_tail = tail and calm >= STEADY_STEPS
        if chunks and settled_tail and math.isfinite(current):
            rate = abs(current) * dt * inv_cap  # SoC change per step
            chunk = n - kl
            if rate > 0.0:
                chunk = min(chunk, max(math.floor(SKIP_SOC / rate), 1.0))
            soc_mid = soc - 0.5 * (chunk * dt) * current * inv_cap
            if S[SEGLO + l] <= soc_mid < S[SEGHI + l]:
                steps = chunk
                voc = S[LNS + l] * (seg_slope * (soc_mid - seg_pt) + seg_ocv)
                current = current_for_power_a(pc, p_term, voc)
        h = steps * dt
        # Commit (or keep the state of a lane that is out, fails or is deferred now). Every
        # store is unconditional, a select of the new or the kept value.
        defer = live and settled_tail and not chunks  # left to the caller's closed-form pass
        ok = live and math.isfinite(current) and not defer
        g = h if ok else 0.0  # the step's weight in the accounts
        soc_new = soc - current * h * inv_cap if ok else soc
        v_end = v_new if ok else v
        roll_n, grade_n = S[ROLLN + l], S[GRADEN + l]
        aero_n = f_res - roll_n - grade_n
        S[ECHEM + l] += voc * current * g if ok else 0.0
        S[EINT + l] += current * current * pc.r_pack * g if ok else 0.0
        S[ETERM + l] += p_term * g if ok else 0.0
        S[EINV + l] += (p_term - p_motor) * g if ok else 0.0
        S[ECU + l] += (p_motor - t_em * wm_mid) * g if ok else 0.0
        S[EVISC + l] += drag_nm * wm_mid * g
        S[EGEAR + l] += (p_shaft - p_wheel) * g
        S[EWPOS + l] += max(p_wheel, 0.0) * g
        S[EROLL + l] += roll_n * v_mid * g
        S[EAERO + l] += aero_n * v_mid * g
        S[EGRADE + l] += grade_n * v_mid * g
        S[EBRAKE + l] += -(f_other + f_res) * v_mid * g
        S[DIST + l] += v_mid * g
        p_peak, max_err = S[PPEAK + l], S[MAXERR + l]
        S[PPEAK + l] = max(p_peak, p_term) if ok else p_peak
        S[MAXERR + l] = max(max_err, abs(err)) if ok else max_err
        n_steps = steps if ok else 0.0
        S[SSE + l] += err * err * n_steps
        S[NERR + l] += n_steps
        if full_demand:  # the step-crossing records of V10 and t_0-100 (see OUTPUTS)
            t0 = kl * dt
            at10 = ok and t0 < 10.0 <= t0 + h  # V10 interpolates within this step (`_unload`)
            v10_at, v10_v0, v10_v1 = S[V10AT + l], S[V10V0 + l], S[V10V1 + l]
            S[V10AT + l] = t0 if at10 else v10_at
            S[V10V0 + l] = v if at10 else v10_v0
            S[V10V1 + l] = v_new if at10 else v10_v1
            t100_at, t100_v0, t100_v1 = S[T100AT + l], S[T100V0 + l], S[T100V1 + l]
            at100 = ok and t100_at < 0.0 and v < KMH_100 <= v_new
            S[T100AT + l] = t0 if at100 else t100_at
            S[T100V0 + l] = v if at100 else t100_v0
            S[T100V1 + l] = v_new if at100 else t100_v1
        S[TRV + l], S[TRCUR + l], S[TRPTERM + l], S[TRTEM + l], S[TRWM + l] = (
            v, current, p_term, t_em, wm)
        S[V + l], S[SOC + l] = v_end, soc_new
        integ0, calm0, voc0, v_max, code0 = S[INTEG + l], S[CALM + l], S[VOC + l], \
            S[VMAXR + l], S[CODE + l]
        S[INTEG + l] = integ if ok else integ0
        S[EPREV + l] = err if ok else e_prev
        S[CALM + l] = calm if ok else calm0
        S[VOC + l] = voc if live else voc0
        S[VMAXR + l] = max(v_max, v_end)
        S[KL + l] = kl + n_steps
        fail = float(state_failure(v_end, soc_new))
        code = fail if ok else (FAIL_POWER if live and not defer else code0)
        S[CODE + l] = code
        done = not (ok or defer) or code != 0 or kl + steps >= n
        S[LIVE + l] = 0.0 if done else 1.0
        S[DID + l] = 1.0 if ok else 0.0
        n_live += not done
        n_off += defer or (ok and not S[SEGLO + l] <= soc_new < S[SEGHI + l])
        n_inert += not (ok or defer) or (v == 0.0 and v_new == 0.0 and t_em == 0.0 and err == 0.0
                                         and e_prev == 0.0 and steps == 1.0 and kl == k)
    return n_live, n_inert, n_off


@njit(cache=True, error_model="numpy")
def _advance_lanes(S, nl, kind, full_demand, k, ref_k, ref_tail, dt, inv_dt, steady_from, n):
    """`_advance` of lanes 0..nl-1, vectorised; settled lanes are deferred (not committed).

    One vector loop per demand mode: each drops the other's code (the PID and regen under full
    demand, the V10 and t_0-100 records otherwise).
    """
    if full_demand:
        return _advance(S, 0, nl, kind, True, k, ref_k, ref_tail, dt, inv_dt, steady_from, n,
                        False)
    return _advance(S, 0, nl, kind, False, k, ref_k, ref_tail, dt, inv_dt, steady_from, n, False)


@njit(cache=True, error_model="numpy")
def _advance_settled(S, l, kind, full_demand, k, ref_k, ref_tail, dt, inv_dt, steady_from, n):
    """`_advance` of lane l alone, with the closed-form advance of a settled state."""
    if full_demand:
        return _advance(S, l, l + 1, kind, True, k, ref_k, ref_tail, dt, inv_dt, steady_from,
                        n, True)
    return _advance(S, l, l + 1, kind, False, k, ref_k, ref_tail, dt, inv_dt, steady_from, n,
                    True)


@njit(cache=True, error_model="numpy")
def _set_segment(S, l, soc_pts, ocv_pts, ocv_k):
    """Point lane l at the OCV table segment holding its SoC (the clamped ends as flat ones)."""
    soc = S[SOC + l]
    if soc < soc_pts[0]:
        S[SEGLO + l], S[SEGHI + l] = -math.inf, soc_pts[0]
        S[SEGSLOPE + l], S[SEGPT + l], S[SEGOCV + l] = 0.0, 0.0, ocv_pts[0]
    elif soc >= soc_pts[-1]:
        S[SEGLO + l], S[SEGHI + l] = soc_pts[-1], math.inf
        S[SEGSLOPE + l], S[SEGPT + l], S[SEGOCV + l] = 0.0, 0.0, ocv_pts[-1]
    else:
        j = ocv_segment(soc, soc_pts, int(S[SEGJ + l]))
        S[SEGJ + l] = j
        S[SEGLO + l], S[SEGHI + l] = soc_pts[j], soc_pts[j + 1]
        S[SEGSLOPE + l], S[SEGPT + l], S[SEGOCV + l] = ocv_k[j], soc_pts[j], ocv_pts[j]


@njit(cache=True, error_model="numpy")
def _load(S, l, p, kind, grade, v0, soc_pts, ocv_pts, ocv_k):
    """Fill lane l from the parameter row p."""
    k_g = p[RG] / p[RW]
    m_eff = p[M_KG] + p[J_ROT] * k_g * k_g
    S[KG + l], S[KGE + l], S[INVKGE + l] = k_g, k_g * p[ETA_G], 1.0 / (k_g * p[ETA_G])
    S[ETAPERKG + l], S[KGPERETA + l] = p[ETA_G] / k_g, k_g / p[ETA_G]
    S[MEFF + l], S[INVMEFF + l] = m_eff, 1.0 / m_eff
    S[INVCAP + l] = 1.0 / (p[CAP_AH] * 3600.0 * p[NP])
    S[FSTAT + l] = p[M_KG] * p[G] * (p[CRR] * math.cos(grade) + math.sin(grade))
    S[ROLLN + l] = p[M_KG] * p[G] * p[CRR] * math.cos(grade)
    S[GRADEN + l] = p[M_KG] * p[G] * math.sin(grade)
    S[AEROK + l] = 0.5 * p[RHO] * p[AREA] * p[CD]
    S[ETAINV + l], S[INVETAINV + l], S[MODMAX + l] = p[ETA_INV], 1.0 / p[ETA_INV], p[MOD_MAX]
    S[BVISC + l], S[LKP + l], S[LKI + l], S[LKD + l] = p[B_VISC], p[KP], p[KI], p[KD]
    S[BRAKE + l], S[LNS + l] = p[BRAKE_MAX], p[NS]
    # regen fades in below V_REGEN (fade = min(v / V_REGEN, 1); 1 without a fade speed)
    S[INVVREGEN + l] = 1.0 / p[V_REGEN] if p[V_REGEN] > 0.0 else math.inf
    m, pc = motor_of(p, kind), pack_of(p)
    S[LPMAX + l], S[LCMAX + l], S[LWMAX + l], S[INVBAND + l] = m.pmax, m.cmax, m.wmax, m.inv_band
    S[LEMF + l], S[LRPH + l], S[XPERWM + l], S[TIPH + l] = m.emf, m.r, m.x_per_wm, m.t_iph
    S[KCU + l], S[INV2K + l] = m.k, m.inv_2k
    S[RPACK + l], S[INVRPACK + l], S[INV2R + l] = pc.r_pack, pc.inv_r_pack, pc.inv_2r
    S[IDISMAX + l], S[VMIN + l], S[ICHGMAX + l], S[VMAXPACK + l] = (
        pc.i_dis_max, pc.v_min, pc.i_chg_max, pc.v_max)
    S[V + l], S[SOC + l], S[VMAXR + l], S[LIVE + l] = v0, p[SOC0], v0, 1.0
    S[V10AT + l], S[T100AT + l] = -1.0, -1.0
    _set_segment(S, l, soc_pts, ocv_pts, ocv_k)
    S[VOC + l] = S[LNS + l] * (S[SEGSLOPE + l] * (S[SOC + l] - S[SEGPT + l]) + S[SEGOCV + l])


@njit(cache=True, error_model="numpy")
def _unload(S, l, p, kind, ref, dt, grade, v0, full_demand, o):
    """Lane l's results in the OUTPUTS layout."""
    v = S[V + l]
    err = ref[ref.shape[0] - 1] - v
    o[:] = 0.0
    o[O_DIST], o[O_MAXERR] = S[DIST + l], max(S[MAXERR + l], abs(err))
    o[O_SSE], o[O_NERR] = S[SSE + l] + err * err, S[NERR + l] + 1.0
    o[O_SOC], o[O_ETERM], o[O_EWPOS], o[O_PPEAK] = (
        S[SOC + l], S[ETERM + l], S[EWPOS + l], S[PPEAK + l])
    o[O_VMAXR] = S[VMAXR + l]
    o[O_V10], o[O_T100] = math.nan, math.nan
    if S[V10AT + l] >= 0.0:
        t0, v_a, v_b = S[V10AT + l], S[V10V0 + l], S[V10V1 + l]
        o[O_V10] = v_a + (v_b - v_a) * (10.0 - t0) / dt
    if S[T100AT + l] >= 0.0:
        t0, v_a, v_b = S[T100AT + l], S[T100V0 + l], S[T100V1 + l]
        o[O_T100] = t0 + dt * (KMH_100 - v_a) / (v_b - v_a)
    o[O_ECHEM], o[O_EINT], o[O_EINV], o[O_ECU] = (
        S[ECHEM + l], S[EINT + l], S[EINV + l], S[ECU + l])
    o[O_EVISC], o[O_EGEAR], o[O_EROLL], o[O_EAERO] = (
        S[EVISC + l], S[EGEAR + l], S[EROLL + l], S[EAERO + l])
    o[O_EGRADE], o[O_EBRAKE] = S[EGRADE + l], S[EBRAKE + l]
    m_eff = S[MEFF + l]
    o[O_KE0], o[O_KE1] = 0.5 * m_eff * v0 * v0, 0.5 * m_eff * v * v
    if full_demand:
        o[O_VTERM] = terminal_speed_mps(p, kind, S[VOC + l], grade)


@njit(cache=True, error_model="numpy")
def _record(S, nl, trace, row, ref_k):
    """Trace row of every lane that committed its step."""
    for l in range(nl):
        if S[DID + l] > 0.0:
            trace[l, row, 0] = ref_k
            trace[l, row, 1] = S[TRV + l]
            trace[l, row, 2] = S[SOC + l]
            trace[l, row, 3] = S[TRCUR + l]
            trace[l, row, 4] = S[TRPTERM + l]
            trace[l, row, 5] = S[TRTEM + l]
            trace[l, row, 6] = S[TRWM + l]


@njit(cache=True, error_model="numpy")
def _group(P, kind, ref, nxt, dt, grade, v0, full_demand, soc_pts, ocv_pts, ocv_k, out, trace,
           stride, steady_from):
    """Simulate the designs of P (at most W rows) over ref; fill out and trace; return codes."""
    nl = P.shape[0]
    S = np.zeros(len(LANE_VARS) * W)
    for l in range(nl):
        _load(S, l, P[l], kind, grade, v0, soc_pts, ocv_pts, ocv_k)
    n = ref.shape[0] - 1
    want_trace = trace.shape[0] > 0
    if want_trace:
        steady_from = NEVER  # traces are recorded step by step
    ref_tail = ref[min(steady_from, n)]
    k = 0
    while k < n:
        ref_k = ref[k]
        n_live, n_inert, n_off = _advance_lanes(S, nl, kind, full_demand, k, ref_k, ref_tail,
                                                dt, 1.0 / dt, steady_from, n)
        if n_off:
            for l in range(nl):
                if S[LIVE + l] > 0.0 and S[DID + l] == 0.0:  # deferred: settled on the tail
                    _advance_settled(S, l, kind, full_demand, k, ref_k, ref_tail, dt, 1.0 / dt,
                                     steady_from, n)
                if S[LIVE + l] > 0.0 and not S[SEGLO + l] <= S[SOC + l] < S[SEGHI + l]:
                    _set_segment(S, l, soc_pts, ocv_pts, ocv_k)
            n_live = 0
            for l in range(nl):
                n_live += S[LIVE + l] > 0.0
        if want_trace and k % stride == 0:
            _record(S, nl, trace, k // stride, ref_k)
        if n_live == 0:
            break
        k += 1
        if ref_k == 0.0 and n_inert == nl and not want_trace and nxt[k - 1] > k:
            k = _skip_idle(S, nl, k, nxt[k - 1], dt, full_demand)
    codes = np.zeros(nl, dtype=np.int64)
    for l in range(nl):
        _unload(S, l, P[l], kind, ref, dt, grade, v0, full_demand, out[l])
        codes[l] = int(S[CODE + l])
    return codes


@njit(cache=True, error_model="numpy")
def _skip_idle(S, nl, k, k_next, dt, full_demand):
    """Jump every (inert) lane from step k to k_next, as the steps between would: return k_next."""
    skipped = k_next - k
    for l in range(nl):
        if S[LIVE + l] > 0.0:
            S[NERR + l] += skipped
            S[CALM + l] += skipped
            S[KL + l] += skipped
            if not full_demand:  # V10 is recorded under full demand only (see OUTPUTS)
                continue
            for q in range(k, k_next):  # V10 of a car that has no torque at standstill
                if q * dt < 10.0 <= q * dt + dt:
                    S[V10AT + l], S[V10V0 + l], S[V10V1 + l] = q * dt, 0.0, 0.0
    return k_next


def next_nonzero(ref: np.ndarray) -> np.ndarray:
    """nxt[k]: the first step after k whose reference is non-zero (len(ref) - 1 if none)."""
    n = len(ref) - 1
    nonzero = np.flatnonzero(ref[1:n] != 0.0) + 1
    pos = np.searchsorted(nonzero, np.arange(n), side="right")
    return np.where(pos < len(nonzero), nonzero[np.minimum(pos, len(nonzero) - 1)], n) \
        if len(nonzero) else np.full(n, n, dtype=np.int64)


@njit(cache=True, parallel=True, error_model="numpy")
def _simulate_groups(params, kind, ref, nxt, dt, grade, v0, full_demand, soc_pts, ocv_pts,
                     n_trace, stride, steady_from):
    n = params.shape[0]
    out = np.zeros((n, len(OUTPUTS)))
    codes = np.zeros(n, dtype=np.int64)
    traces = np.full((n if n_trace > 0 else 0, n_trace, len(TRACES)), np.nan)
    ocv_k = ocv_slopes(soc_pts, ocv_pts)
    for g in prange((n + W - 1) // W):
        lo, hi = g * W, min(g * W + W, n)
        tr = traces[lo:hi] if n_trace > 0 else traces
        codes[lo:hi] = _group(params[lo:hi], kind, ref, nxt, dt, grade, v0, full_demand,
                              soc_pts, ocv_pts, ocv_k, out[lo:hi], tr, stride, steady_from)
    return out, codes, traces


def simulate_batch(params, kind, ref, dt, grade, v0, full_demand, soc_pts, ocv_pts, n_trace,
                   stride, steady_from=NEVER):
    """Simulate every row of `params` over `ref` (sampled every dt), W designs at a time.

    `steady_from`: first step from which a settled state may be advanced in closed form (the
    fast path); the default keeps the reference forward simulation step by step.

    Returns (outputs[N, len(OUTPUTS)], codes[N], traces[N or 0, n_trace, len(TRACES)]).
    """
    return _simulate_groups(np.ascontiguousarray(params, dtype=np.float64), kind, ref,
                            next_nonzero(ref).astype(np.int64), dt, grade, v0, full_demand,
                            soc_pts, ocv_pts, n_trace, stride, steady_from)
