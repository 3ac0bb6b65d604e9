"""The fast path (`sim.path: fast`): the same model, evaluated with what a followable trace gives.

While a design's drive envelope never binds, the forward kernel's speed obeys
v' = a_cmd - F_res(v) / m_eff (the PID, anti-windup and standstill hold included): it depends on
the design only through its moving mass m_eff. Two node trajectories, at the batch's smallest and
largest 1 / m_eff, carry every design by linear interpolation in 1 / m_eff (off by ~1e-9 m/s over
NEDC). With the speed known, every step of a design is a recurrence-free quasi-static pass: demand
torque, check against precomputed envelope bounds, regen limit, electrical powers; the SoC moves
once per block of steps at the block's OCV. Standstill steps without demand are dropped.

A design whose demand reaches its drive envelope anywhere cannot follow the trajectory: it is
flagged and simulated by the forward kernel. Performance tests (full demand, or a constant
reference the car must first reach) run on the forward kernel, whose settled tail is advanced in
closed form (`steady_from`). With traces requested, a scenario runs forward.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from evpipe.components.battery import current_for_power_a, ocv_segment, ocv_slopes, open_circuit_v
from evpipe.components.motor import copper_coeff
from evpipe.components.transmission import shaft_torque_nm, wheel_force_n
from evpipe.sim import kernel as K

PATHS = ("fast", "forward")
#: Code of a design the quasi-static pass cannot evaluate (its drive envelope binds): run forward.
NEEDS_FORWARD = -1
BLOCK = 64  # active steps per SoC/OCV update
# Node trajectories sit at m_eff = M (1 + NODE_STEP g): a design interpolates between the two
# around it, so its result does not depend on the rest of the batch.
NODE_STEP = 0.01
DRIVE_MARGIN = 1e-3  # a demand within this fraction of the drive envelope goes forward
NG = 24  # motor-speed cells of the envelope bounds
SOC_BAND = 0.05  # SoC half-width over which the envelope bounds hold
# Parameters that shape the node trajectory besides m_eff: they must be equal across the batch.
TRAJECTORY_PARAMS = (K.M_KG, K.AREA, K.CD, K.CRR, K.RHO, K.G, K.KP, K.KI, K.KD, K.BRAKE_MAX)
# Node statistics of a trajectory, interpolated per design like the speeds.
(S_MAXERR, S_SSE, S_NERR, S_VMAX, S_VEND) = range(5)


@njit(cache=True, error_model="numpy")
def _pack_ocv(p, soc, soc_pts, ocv_pts, ocv_k):
    """Pack OCV of a parameter row at one SoC (its table segment searched from the start)."""
    return open_circuit_v(soc, p[K.NS], soc_pts, ocv_pts, ocv_k, ocv_segment(soc, soc_pts, 0))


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
    voc_lo = _pack_ocv(p, soc_lo, soc_pts, ocv_pts, ocv_k)
    voc_hi = _pack_ocv(p, soc_hi, soc_pts, ocv_pts, ocv_k)
    dw = p[K.WMAX] / NG
    regen_prev = 0.0
    for i in range(NG + 1):
        w = i * dw
        drive[i] = K.drive_limit_nm(p, kind, w, voc_lo) * (1.0 - 1e-9)
        regen_top = min(K.regen_limit_nm(p, kind, w, voc_lo), K.regen_limit_nm(p, kind, w, voc_hi))
        regen[i] = (regen_top if i == 0 else min(regen_top, regen_prev)) * (1.0 - 1e-9)
        regen_prev = regen_top


@njit(cache=True, error_model="numpy")
def pid_trajectory(p, ref, dt, grade, v0, m_eff, speed, accel_cmd, stats):
    """The forward kernel's speed for a design with moving mass m_eff whose envelopes never bind.

    Fills speed[0..n], accel_cmd[0..n-1] (the PID's acceleration demand) and `stats`.
    """
    f_static = p[K.M_KG] * p[K.G] * (p[K.CRR] * math.cos(grade) + math.sin(grade))
    aero_k = 0.5 * p[K.RHO] * p[K.AREA] * p[K.CD]
    n = ref.shape[0] - 1
    v, integ, e_prev = v0, 0.0, ref[0] - v0
    max_err = sse = 0.0
    v_max = v0
    for k in range(n):
        speed[k] = v
        err = ref[k] - v
        a_cmd = max(p[K.KP] * err + p[K.KI] * integ + p[K.KD] * (err - e_prev) / dt,
                    -p[K.BRAKE_MAX])
        if not (a_cmd <= -p[K.BRAKE_MAX] and err < 0.0):
            integ += err * dt
        e_prev = err
        accel_cmd[k] = a_cmd
        v_new = max(v + dt * (m_eff * a_cmd - (f_static + aero_k * v * v)) / m_eff, 0.0)
        max_err = max(max_err, abs(err))
        sse += err * err
        v = v_new
        v_max = max(v_max, v)
    speed[n] = v
    err = ref[n] - v
    stats[S_MAXERR], stats[S_SSE], stats[S_NERR] = max(max_err, abs(err)), sse + err * err, n + 1
    stats[S_VMAX], stats[S_VEND] = v_max, v


@njit(cache=True, error_model="numpy")
def _active_steps(speed_a, speed_b, accel_a, accel_b):
    """Steps where either node moves or demands traction (standstill without demand is inert)."""
    n = accel_a.shape[0]
    keep = np.empty(n, dtype=np.bool_)
    for k in range(n):
        moving = max(speed_a[k], speed_a[k + 1], speed_b[k], speed_b[k + 1]) > 0.0
        keep[k] = moving or max(accel_a[k], accel_b[k]) > 0.0
    return np.nonzero(keep)[0]


@njit(cache=True, error_model="numpy")
def _demand_frontier(speed_a, speed_b, accel_a, accel_b):
    """Points (speed, acceleration demand) below both nodes that no other such point dominates.

    A design's demand torque rises with both, and its envelope falls with speed, so a design
    whose envelope fails at one of these points surely cannot follow (checked before the pass).
    """
    v = np.minimum(speed_a[:-1], speed_b[:-1])
    a = np.minimum(accel_a, accel_b)
    order = np.argsort(-v)
    keep = []
    a_best = 0.0
    for k in order:
        if a[k] > a_best:
            keep.append(k)
            a_best = a[k]
    idx = np.array(keep, dtype=np.int64)
    return v[idx], a[idx]


@njit(cache=True, error_model="numpy")
def _surely_saturates(p, kind, soc_pts, ocv_pts, ocv_k, front_v, front_a):
    """True when the drive envelope, even at the pass's highest OCV, misses a frontier point."""
    k_g = p[K.RG] / p[K.RW]
    m_eff = p[K.M_KG] + p[K.J_ROT] * k_g * k_g
    soc = min(p[K.SOC0] + SOC_BAND, 1.0)
    voc = _pack_ocv(p, soc, soc_pts, ocv_pts, ocv_k)
    for q in range(front_v.shape[0]):
        wm = k_g * front_v[q]
        t_req = shaft_torque_nm(m_eff * front_a[q], k_g, p[K.ETA_G]) + p[K.B_VISC] * wm
        if t_req > K.drive_limit_nm(p, kind, wm, voc):
            return True
    return False


@njit(cache=True, error_model="numpy")
def _cycle_one(p, kind, dt, grade, v0, soc_pts, ocv_pts, ocv_k, nodes, w, stats_a, stats_b, out):
    """Quasi-static pass of one design along the interpolated trajectory; fill `out`, return code.

    `nodes` rows: speed at step start, its node difference, speed at step end, its difference,
    acceleration demand, its difference (active steps only); w: the design's interpolation weight.
    """
    k_g = p[K.RG] / p[K.RW]
    m_eff = p[K.M_KG] + p[K.J_ROT] * k_g * k_g
    cap_as = p[K.CAP_AH] * 3600.0 * p[K.NP]
    pack = K.pack_of(p)
    r_pack = pack.r_pack
    roll_n = p[K.M_KG] * p[K.G] * p[K.CRR] * math.cos(grade)
    grade_n = p[K.M_KG] * p[K.G] * math.sin(grade)
    aero_k = 0.5 * p[K.RHO] * p[K.AREA] * p[K.CD]
    fade_k = 1.0 / p[K.V_REGEN] if p[K.V_REGEN] > 0.0 else math.inf
    # Reciprocals hoisted out of the step loop (shaft torque, copper loss, inverter, brake force).
    t_per_f_pos, t_per_f_neg = 1.0 / (k_g * p[K.ETA_G]), p[K.ETA_G] / k_g
    k_cu = copper_coeff(kind, p[K.EMF], p[K.R_PH])
    eta_inv, inv_eta_inv, m_per_dt = p[K.ETA_INV], 1.0 / p[K.ETA_INV], m_eff / dt
    soc = p[K.SOC0]
    j = ocv_segment(soc, soc_pts, 0)
    drive_lb, regen_lb = np.empty(NG + 1), np.empty(NG + 1)
    inv_dw = NG / p[K.WMAX]
    soc_lo, soc_hi = 1.0, 0.0
    e_chem = e_int = e_term = e_inv = e_cu = e_visc = e_gear = e_wpos = 0.0
    e_roll = e_aero = e_grade = e_brake = dist = p_peak = 0.0
    n_act = nodes.shape[1]
    for b0 in range(0, n_act, BLOCK):
        j = ocv_segment(soc, soc_pts, j)
        voc = open_circuit_v(soc, p[K.NS], soc_pts, ocv_pts, ocv_k, j)
        inv_voc = 1.0 / voc
        if not soc_lo <= soc <= soc_hi:
            soc_lo, soc_hi = max(soc - SOC_BAND, 0.0), min(soc + SOC_BAND, 1.0)
            envelope_bounds(p, kind, soc_lo, soc_hi, soc_pts, ocv_pts, ocv_k, drive_lb, regen_lb)
        charge = 0.0
        for q in range(b0, min(b0 + BLOCK, n_act)):
            v = nodes[0, q] + w * nodes[1, q]
            v_new = nodes[2, q] + w * nodes[3, q]
            f_dem = m_eff * (nodes[4, q] + w * nodes[5, q])
            wm = k_g * v
            drag_nm = p[K.B_VISC] * wm
            t_req = f_dem * (t_per_f_pos if f_dem >= 0.0 else t_per_f_neg) + drag_nm
            t_em = t_req
            cell = min(int(wm * inv_dw) + 1, NG)
            if t_req > drive_lb[cell]:
                if t_req > K.drive_limit_nm(p, kind, wm, voc) * (1.0 - DRIVE_MARGIN):
                    return NEEDS_FORWARD
            elif t_req < 0.0:
                fade = min(v * fade_k, 1.0)
                if -t_req > regen_lb[cell] * fade:
                    t_em = max(t_req, -K.regen_limit_nm(p, kind, wm, voc) * fade)
            f_motor = wheel_force_n(t_em - drag_nm, k_g, p[K.ETA_G])
            v_mid = 0.5 * (v + v_new)
            wm_mid = k_g * v_mid
            p_wheel = f_motor * v_mid
            p_motor = t_em * wm_mid + k_cu * t_em * t_em
            p_term = p_motor * (inv_eta_inv if p_motor >= 0.0 else eta_inv)
            if r_pack > 0.0:
                current = current_for_power_a(pack, p_term, voc)
            else:
                current = p_term * inv_voc
            aero_n = aero_k * v * v
            f_res = roll_n + grade_n + aero_n
            charge += current * dt
            e_chem += voc * current * dt
            e_int += current * current * r_pack * dt
            e_term += p_term * dt
            e_inv += (p_term - p_motor) * dt
            e_cu += (p_motor - t_em * wm_mid) * dt
            e_visc += drag_nm * wm_mid * dt
            e_gear += ((t_em - drag_nm) * wm_mid - p_wheel) * dt
            e_wpos += max(p_wheel, 0.0) * dt
            e_roll += roll_n * v_mid * dt
            e_aero += aero_n * v_mid * dt
            e_grade += grade_n * v_mid * dt
            e_brake += -(m_per_dt * (v_new - v) - f_motor + f_res) * v_mid * dt
            dist += v_mid * dt
            p_peak = max(p_peak, p_term)
        if not math.isfinite(charge):
            return K.FAIL_POWER
        soc -= charge / cap_as
        if soc <= 0.0:
            return K.FAIL_DEPLETED
    stat = stats_a + w * (stats_b - stats_a)
    out[:] = 0.0
    out[K.O_DIST], out[K.O_MAXERR], out[K.O_SSE] = dist, stat[S_MAXERR], stat[S_SSE]
    out[K.O_NERR], out[K.O_SOC], out[K.O_ETERM], out[K.O_EWPOS] = stat[S_NERR], soc, e_term, e_wpos
    out[K.O_PPEAK], out[K.O_VMAXR], out[K.O_V10] = p_peak, stat[S_VMAX], math.nan
    out[K.O_T100], out[K.O_ECHEM], out[K.O_EINT], out[K.O_EINV] = math.nan, e_chem, e_int, e_inv
    out[K.O_ECU], out[K.O_EVISC], out[K.O_EGEAR], out[K.O_EROLL] = e_cu, e_visc, e_gear, e_roll
    out[K.O_EAERO], out[K.O_EGRADE], out[K.O_EBRAKE] = e_aero, e_grade, e_brake
    out[K.O_KE0], out[K.O_KE1] = 0.5 * m_eff * v0 * v0, 0.5 * m_eff * stat[S_VEND] * stat[S_VEND]
    return 0


@njit(cache=True, parallel=True, error_model="numpy")
def cycle_batch(params, kind, ref, dt, grade, v0, soc_pts, ocv_pts, m_a, m_b):
    """Quasi-static pass of designs with m_eff in [m_a, m_b] over a tracked trace.

    Every row must share the TRAJECTORY_PARAMS of row 0. Returns (outputs, codes); codes
    NEEDS_FORWARD mark the designs to simulate forward.
    """
    n, n_steps = params.shape[0], ref.shape[0] - 1
    k_g = params[:, K.RG] / params[:, K.RW]
    u = 1.0 / (params[:, K.M_KG] + params[:, K.J_ROT] * k_g * k_g)
    u_lo, u_hi = 1.0 / m_a, 1.0 / m_b
    speed = np.empty((2, n_steps + 1))
    accel = np.empty((2, n_steps))
    stats = np.empty((2, 5))
    for node, m_node in enumerate((m_a, m_b)):
        pid_trajectory(params[0], ref, dt, grade, v0, m_node, speed[node], accel[node],
                       stats[node])
    act = _active_steps(speed[0], speed[1], accel[0], accel[1])
    nodes = np.empty((6, act.shape[0]))
    for q in range(act.shape[0]):
        k = act[q]
        nodes[0, q], nodes[1, q] = speed[0, k], speed[1, k] - speed[0, k]
        nodes[2, q], nodes[3, q] = speed[0, k + 1], speed[1, k + 1] - speed[0, k + 1]
        nodes[4, q], nodes[5, q] = accel[0, k], accel[1, k] - accel[0, k]
    ocv_k = ocv_slopes(soc_pts, ocv_pts)
    out = np.zeros((n, len(K.OUTPUTS)))
    codes = np.zeros(n, dtype=np.int64)
    du = u_hi - u_lo
    front_v, front_a = _demand_frontier(speed[0], speed[1], accel[0], accel[1])
    for i in prange(n):
        if _surely_saturates(params[i], kind, soc_pts, ocv_pts, ocv_k, front_v, front_a):
            codes[i] = NEEDS_FORWARD
            continue
        w = (u[i] - u_lo) / du
        codes[i] = _cycle_one(params[i], kind, dt, grade, v0, soc_pts, ocv_pts, ocv_k, nodes, w,
                              stats[0], stats[1], out[i])
    return out, codes


def steady_from(ref: np.ndarray) -> int:
    """First step from which the reference stays constant (where a settled state may be skipped)."""
    changes = np.flatnonzero(ref != ref[-1])
    return int(changes[-1]) + 1 if changes.size else 0


def _forward(params, kind, scen, soc_pts, ocv_pts):
    out, codes, _ = K.simulate_batch(
        params, kind, scen.speed_ref_mps, scen.dt_s, scen.grade_rad, scen.speed_init_mps,
        scen.full_demand, soc_pts, ocv_pts, 0, 1, steady_from(scen.speed_ref_mps))
    return out, codes


def simulate_scenario(params, kind, scen, soc_pts, ocv_pts) -> tuple[np.ndarray, np.ndarray]:
    """One scenario on the fast path: (outputs, codes) in the forward kernel's layout.

    Tracked traces (cycles, grade holds) take the quasi-static pass when the batch shares its
    trajectory parameters; the designs it flags, and every other scenario, run forward.
    """
    shared = (params[:, TRAJECTORY_PARAMS] == params[0, TRAJECTORY_PARAMS]).all()
    if scen.full_demand or scen.kind == "max_speed" or not shared:
        return _forward(params, kind, scen, soc_pts, ocv_pts)
    k_g = params[:, K.RG] / params[:, K.RW]
    m_ratio = (params[:, K.M_KG] + params[:, K.J_ROT] * k_g * k_g) / params[0, K.M_KG]
    node = np.floor((m_ratio - 1.0) / NODE_STEP)
    out = np.empty((len(params), len(K.OUTPUTS)))
    codes = np.empty(len(params), dtype=np.int64)
    for g in np.unique(node):
        rows = np.flatnonzero(node == g)
        m_a, m_b = (params[0, K.M_KG] * (1.0 + NODE_STEP * x) for x in (g, g + 1))
        out[rows], codes[rows] = cycle_batch(
            params[rows], kind, scen.speed_ref_mps, scen.dt_s, scen.grade_rad,
            scen.speed_init_mps, soc_pts, ocv_pts, m_a, m_b)
    redo = np.flatnonzero(codes == NEEDS_FORWARD)
    if redo.size:
        out[redo], codes[redo] = _forward(params[redo], kind, scen, soc_pts, ocv_pts)
    return out, codes
