"""The fast path (`sim.path: fast`): the same model, evaluated with what a followable trace gives.

While a design's drive envelope never binds, the forward kernel's speed obeys
v' = a_cmd - F_res(v) / m_eff (the PID, anti-windup and standstill hold included): it depends on
the design only through its moving mass m_eff. Two node trajectories, at the batch's smallest and
largest 1 / m_eff, carry every design by linear interpolation in 1 / m_eff (off by ~1e-9 m/s over
NEDC). With the speed known, every step of a design is a recurrence-free quasi-static pass: demand
torque, check against precomputed envelope bounds, regen limit, electrical powers; the SoC moves
once per block of steps at the block's OCV. Standstill steps without demand are dropped (unless
an auxiliary load draws power there).

A design whose demand reaches its drive envelope cannot follow the trajectory from there on: the
pass hands it over to the forward kernel at the start of an earlier block of steps (at least
HANDOVER_STEPS before the first step that binds), with its state there: the trajectory's speed,
PID integral and error, the pass's SoC, energy flows and peak power, the trajectory's tracking
statistics so far. Until it binds a design's speed is the trajectory's, so the forward kernel
carries on as if it had simulated those steps itself. In a 100 x 100 study of the paper's
problem, most designs that bind do so first in the EUDC's last acceleration (10th to 90th
percentile 1,037-1,107 s into NEDC's 1,180 s), so the forward kernel takes about their last
100 s.
Performance tests (full demand, or a constant reference the car must first reach) run on the
forward kernel, whose settled tail is advanced in closed form (`steady_from`). With traces
requested, a scenario runs forward.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from evpipe.components.battery import (
    current_for_power_a,
    ocv_segment,
    ocv_slopes,
    open_circuit_v,
    soc_after,
)
from evpipe.components.controller import (
    braking_saturated,
    demand_mps2,
    integrated,
    inv_fade_speed,
    regen_fade,
)
from evpipe.components.inverter import battery_power_w
from evpipe.components.motor import electrical_power_w
from evpipe.components.transmission import shaft_torque_nm, wheel_force_n
from evpipe.components.vehicle import kinetic_energy_j, road_load_n, speed_after_mps
from evpipe.sim import kernel as K
from evpipe.sim.kernel import H
from evpipe.sim.layout import OUTPUTS, O, P
from evpipe.sim.step import (
    FAIL_DEPLETED,
    FAIL_POWER,
    FAIL_SOC_MIN,
    FLOWS,
    add_flows,
    battery_efficiency,
    drive_limit_nm,
    envelope_span_rad_s,
    flows_to_outputs,
    gear_of,
    loads_of,
    motor_of,
    moving_mass_of,
    moving_masses,
    pack_of,
    regen_limit_nm,
    step_flows_w,
    traction_limit_nm,
    traction_nm,
    viscous_of,
)

PATHS = ("fast", "forward")
#: Code of a design the quasi-static pass cannot finish (its drive envelope binds): the forward
#: kernel takes it on from its hand-over state.
NEEDS_FORWARD = -1
HANDOVER_STEPS = 10  # a design is handed over at least this many active steps before it binds
BLOCK = 64  # active steps per SoC/OCV update
# Node trajectories sit at m_eff = M (1 + NODE_STEP g): a design interpolates between the two
# around it, so its result does not depend on the rest of the batch.
NODE_STEP = 0.01
DRIVE_MARGIN = 1e-3  # a demand within this fraction of the drive envelope goes forward
NG = 24  # motor-speed cells of the envelope bounds
SOC_BAND = 0.05  # SoC half-width over which the envelope bounds hold
# Parameters that shape the node trajectory besides m_eff: they must be equal across the batch.
TRAJECTORY_PARAMS = (P.vehicle_mass_kg, P.vehicle_frontal_area_m2, P.vehicle_drag_coefficient,
                     P.vehicle_rolling_coefficient, P.vehicle_air_density_kg_m3,
                     P.vehicle_gravity_mps2, P.controller_kp_per_s, P.controller_ki_per_s2,
                     P.controller_kd, P.controller_brake_decel_max_mps2)
# Node statistics of a trajectory, interpolated per design like the speeds.
(S_MAXERR, S_SSE, S_NERR, S_VMAX, S_VEND) = range(5)
# A node trajectory's state at the start of each step: PID integral and error, and the tracking
# statistics of the steps before (largest error, sum of squared errors, top speed so far).
(N_INTEG, N_EPREV, N_MAXERR, N_SSE, N_VMAX) = range(5)


@njit(cache=True, error_model="numpy")
def _pack_ocv(p, soc, soc_pts, ocv_pts, ocv_k):
    """Pack OCV of a parameter row at one SoC (its table segment searched from the start)."""
    return open_circuit_v(soc, p[P.battery_n_series], soc_pts, ocv_pts, ocv_k,
                          ocv_segment(soc, soc_pts, 0))


@njit(cache=True, error_model="numpy")
def envelope_bounds(p, kind, grade, soc_lo, soc_hi, soc_pts, ocv_pts, ocv_k, drive, regen, tabs):
    """Lower bounds of the drive and regen envelopes on the motor-speed cells of [0, span]
    (`envelope_span_rad_s`).

    Cell i is (i - 1, i] * span / NG. The motor's drive envelope falls with speed and rises with
    the OCV, the grip limit rises with speed; the regen one is rising-then-falling in the OCV,
    falls with the SoC and falls with speed or (phasor reading) rises then falls in it. So the
    drive value at the cell's top speed with the grip's at its bottom, and the regen values at
    both ends of the cell, at the ends of the SoC range, bound the envelopes for any speed in the
    cell and SoC in range. A demand inside the bound needs no envelope evaluation; the margin
    absorbs round-off.
    """
    voc_lo = _pack_ocv(p, soc_lo, soc_pts, ocv_pts, ocv_k)
    voc_hi = _pack_ocv(p, soc_hi, soc_pts, ocv_pts, ocv_k)
    dw = envelope_span_rad_s(p) / NG
    inv_k_g = p[P.transmission_wheel_radius_m] / p[P.transmission_gear_ratio]
    regen_prev = 0.0
    for i in range(NG + 1):
        w = i * dw
        grip = traction_limit_nm(p, kind, max(i - 1, 0) * dw * inv_k_g, grade)
        drive[i] = min(drive_limit_nm(p, kind, w, voc_lo, tabs), grip) * (1.0 - 1e-9)
        regen_top = min(regen_limit_nm(p, kind, w, voc_lo, soc_lo, tabs),
                        regen_limit_nm(p, kind, w, voc_hi, soc_hi, tabs))
        regen[i] = (regen_top if i == 0 else min(regen_top, regen_prev)) * (1.0 - 1e-9)
        regen_prev = regen_top


@njit(cache=True, error_model="numpy")
def pid_trajectory(p, ref, dt, grade, v0, m_eff, speed, accel_cmd, stats, state):
    """The forward kernel's speed for a design with moving mass m_eff whose envelopes never bind.

    Fills speed[0..n], accel_cmd[0..n-1] (the PID's acceleration demand), `stats` and
    state[:, 0..n-1] (N_INTEG ... at each step's start).
    """
    f_static, _, _, aero_k = loads_of(p, grade)
    kp, ki, kd = p[P.controller_kp_per_s], p[P.controller_ki_per_s2], p[P.controller_kd]
    brake_max = p[P.controller_brake_decel_max_mps2]
    inv_m_eff, inv_dt = 1.0 / m_eff, 1.0 / dt
    n = ref.shape[0] - 1
    v, integ, e_prev = v0, 0.0, ref[0] - v0
    max_err = sse = 0.0
    v_max = v0
    for k in range(n):
        speed[k] = v
        state[N_INTEG, k], state[N_EPREV, k], state[N_MAXERR, k] = integ, e_prev, max_err
        state[N_SSE, k], state[N_VMAX, k] = sse, v_max
        err = ref[k] - v
        a_cmd = demand_mps2(kp, ki, kd, brake_max, err, integ, e_prev, inv_dt)
        integ = integrated(integ, err, dt, braking_saturated(a_cmd, brake_max, err))
        e_prev = err
        accel_cmd[k] = a_cmd
        v_new = speed_after_mps(v, dt, m_eff * a_cmd - road_load_n(v, f_static, aero_k),
                                inv_m_eff)
        max_err = max(max_err, abs(err))
        sse += err * err
        v = v_new
        v_max = max(v_max, v)
    speed[n] = v
    err = ref[n] - v
    stats[S_MAXERR], stats[S_SSE], stats[S_NERR] = max(max_err, abs(err)), sse + err * err, n + 1
    stats[S_VMAX], stats[S_VEND] = v_max, v


@njit(cache=True, error_model="numpy")
def _active_steps(speed_a, speed_b, accel_a, accel_b, every):
    """Steps where either node moves or demands traction (standstill without demand is inert);
    `every` step when an auxiliary load draws power at standstill too."""
    n = accel_a.shape[0]
    keep = np.empty(n, dtype=np.bool_)
    for k in range(n):
        moving = max(speed_a[k], speed_a[k + 1], speed_b[k], speed_b[k + 1]) > 0.0
        keep[k] = every or moving or max(accel_a[k], accel_b[k]) > 0.0
    return np.nonzero(keep)[0]


@njit(cache=True, error_model="numpy")
def _cycle_one(p, kind, dt, grade, v0, soc_pts, ocv_pts, ocv_k, nodes, w, stats_a, stats_b, out,
               tabs, tabled, act, state_a, state_b, start):
    """Quasi-static pass of one design along the interpolated trajectory; fill `out`, return code.

    `nodes` rows: speed at step start, its node difference, speed at step end, its difference,
    acceleration demand, its difference (active steps only, the steps `act`); w: the design's
    interpolation weight. A design that binds gets NEEDS_FORWARD and, in `start`, its hand-over
    state (`kernel.START`) at the start of a block of steps before it binds (`_hand_over`).
    """
    gc, m, pack, m_eff = gear_of(p), motor_of(p, kind), pack_of(p), moving_mass_of(p)
    k_g = gc.k_g
    f_static, roll_n, grade_n, aero_k = loads_of(p, grade)
    fade_k = inv_fade_speed(p[P.controller_regen_min_speed_mps])
    b_visc, aux = viscous_of(p, kind), p[P.vehicle_aux_power_w]
    a_trac = p[P.vehicle_traction_accel_max_mps2]
    eta_inv, inv_eta_inv, inv_dt = p[P.inverter_efficiency], 1.0 / p[P.inverter_efficiency], \
        1.0 / dt
    soc = p[P.battery_soc_init]
    j = ocv_segment(soc, soc_pts, 0)
    drive_lb, regen_lb = np.empty(NG + 1), np.empty(NG + 1)
    inv_dw = NG / envelope_span_rad_s(p)
    soc_lo, soc_hi = 1.0, 0.0
    acc = np.zeros(len(FLOWS))
    p_peak = 0.0
    n_act = nodes.shape[1]
    # The state at the start of this block and of the one before: where a design is handed over.
    snap_soc, snap_peak = np.full(2, p[P.battery_soc_init]), np.zeros(2)
    snap_at, snap_acc = np.zeros(2, np.int64), np.zeros((2, len(FLOWS)))
    for b0 in range(0, n_act, BLOCK):
        snap_soc[0], snap_peak[0], snap_at[0] = snap_soc[1], snap_peak[1], snap_at[1]
        snap_acc[0] = snap_acc[1]
        snap_soc[1], snap_peak[1], snap_at[1] = soc, p_peak, b0
        snap_acc[1] = acc
        j = ocv_segment(soc, soc_pts, j)
        voc = open_circuit_v(soc, p[P.battery_n_series], soc_pts, ocv_pts, ocv_k, j)
        if not soc_lo <= soc <= soc_hi:
            soc_lo, soc_hi = max(soc - SOC_BAND, 0.0), min(soc + SOC_BAND, 1.0)
            envelope_bounds(p, kind, grade, soc_lo, soc_hi, soc_pts, ocv_pts, ocv_k, drive_lb,
                            regen_lb, tabs)
        charge = 0.0
        for q in range(b0, min(b0 + BLOCK, n_act)):
            v = nodes[0, q] + w * nodes[1, q]
            v_new = nodes[2, q] + w * nodes[3, q]
            f_dem = m_eff * (nodes[4, q] + w * nodes[5, q])
            wm = k_g * v
            drag_nm = b_visc * wm
            t_req = shaft_torque_nm(gc, f_dem) + drag_nm
            t_em = t_req
            f_res = road_load_n(v, f_static, aero_k)
            cell = min(int(wm * inv_dw) + 1, NG)
            if t_req > drive_lb[cell]:
                t_max = min(drive_limit_nm(p, kind, wm, voc, tabs),
                            traction_nm(gc, m_eff, a_trac, f_res, drag_nm))
                if t_req > t_max * (1.0 - DRIVE_MARGIN):
                    i = 1 if q - b0 >= HANDOVER_STEPS else 0
                    _hand_over(p, v0, nodes, w, act, state_a, state_b, snap_at[i], snap_soc[i],
                               snap_peak[i], snap_acc[i], start)
                    return NEEDS_FORWARD
            elif t_req < 0.0:
                fade = regen_fade(v, fade_k)
                if -t_req > regen_lb[cell] * fade:
                    t_em = max(t_req, -regen_limit_nm(p, kind, wm, voc, soc, tabs) * fade)
            f_motor = wheel_force_n(gc, t_em - drag_nm)
            wm_mid = k_g * (0.5 * (v + v_new))
            p_motor = electrical_power_w(m, tabs, t_em, wm_mid, tabled)
            p_term = battery_power_w(p_motor, eta_inv, inv_eta_inv) + aux
            eta_b, inv_eta_b = battery_efficiency(pack, tabs, p_term, tabled)
            current = current_for_power_a(pack, p_term, voc, eta_b, inv_eta_b)
            charge += current * dt
            flows = step_flows_w(voc, current, p_term, aux, p_motor, t_em, drag_nm, f_motor,
                                 wm_mid, v, v_new, inv_dt, m_eff, roll_n, grade_n, f_res)
            add_flows(acc, 0, 1, flows, dt)
            p_peak = max(p_peak, p_term)
        if not math.isfinite(charge):
            return FAIL_POWER
        soc = soc_after(soc, charge, 1.0, pack.inv_capacity_as)
        if soc <= 0.0:
            return FAIL_DEPLETED
        if soc <= pack.soc_min:
            return FAIL_SOC_MIN
    stat = stats_a + w * (stats_b - stats_a)
    out[:] = 0.0
    flows_to_outputs(acc, 0, 1, out)
    out[O.max_abs_error_mps], out[O.sum_sq_error] = stat[S_MAXERR], stat[S_SSE]
    out[O.n_error], out[O.soc_end], out[O.p_terminal_peak_w] = stat[S_NERR], soc, p_peak
    out[O.v_max_reached_mps], out[O.v10_mps], out[O.t_100kmh_s] = stat[S_VMAX], math.nan, \
        math.nan
    out[O.ke_start_j] = kinetic_energy_j(m_eff, v0)
    out[O.ke_end_j] = kinetic_energy_j(m_eff, stat[S_VEND])
    return 0


@njit(cache=True, error_model="numpy")
def _hand_over(p, v0, nodes, w, act, state_a, state_b, q, soc, p_peak, acc, start):
    """The START row of a design handed over at active step q (where the pass had soc, p_peak
    and the flows acc): step 0 is the forward kernel's own start."""
    start[:] = 0.0
    start[H.soc], start[H.v], start[H.v_max_reached] = soc, v0, v0
    if q == 0:
        return
    k = act[q]
    st = state_a[:, k] + w * (state_b[:, k] - state_a[:, k])
    start[H.step], start[H.v] = k, nodes[0, q] + w * nodes[1, q]
    start[H.integ], start[H.e_prev] = st[N_INTEG], st[N_EPREV]
    start[H.p_peak], start[H.max_err], start[H.sse] = p_peak, st[N_MAXERR], st[N_SSE]
    start[H.n_err], start[H.v_max_reached] = k, st[N_VMAX]
    for i in range(len(FLOWS)):
        start[H.e_chemical_j + i] = acc[i]  # FLOWS order


@njit(cache=True, parallel=True, error_model="numpy")
def cycle_batch(params, kind, ref, dt, grade, v0, soc_pts, ocv_pts, m_a, m_b, tabs, tabled):
    """Quasi-static pass of designs with m_eff in [m_a, m_b] over a tracked trace.

    Every row must share the TRAJECTORY_PARAMS of row 0. Returns (outputs, codes, start);
    codes NEEDS_FORWARD mark the designs the forward kernel takes on, from their `start` rows
    (`kernel.START`).
    """
    n, n_steps = params.shape[0], ref.shape[0] - 1
    u = 1.0 / moving_masses(params)
    u_lo, u_hi = 1.0 / m_a, 1.0 / m_b
    speed = np.empty((2, n_steps + 1))
    accel = np.empty((2, n_steps))
    stats = np.empty((2, 5))
    state = np.empty((2, 5, n_steps))
    for node, m_node in enumerate((m_a, m_b)):
        pid_trajectory(params[0], ref, dt, grade, v0, m_node, speed[node], accel[node],
                       stats[node], state[node])
    act = _active_steps(speed[0], speed[1], accel[0], accel[1],
                        params[:, P.vehicle_aux_power_w].max() > 0.0)
    nodes = np.empty((6, act.shape[0]))
    for q in range(act.shape[0]):
        k = act[q]
        nodes[0, q], nodes[1, q] = speed[0, k], speed[1, k] - speed[0, k]
        nodes[2, q], nodes[3, q] = speed[0, k + 1], speed[1, k + 1] - speed[0, k + 1]
        nodes[4, q], nodes[5, q] = accel[0, k], accel[1, k] - accel[0, k]
    ocv_k = ocv_slopes(soc_pts, ocv_pts)
    out = np.zeros((n, len(OUTPUTS)))
    codes = np.zeros(n, dtype=np.int64)
    start = np.zeros((n, len(K.START)))
    du = u_hi - u_lo
    for i in prange(n):
        w = (u[i] - u_lo) / du
        codes[i] = _cycle_one(params[i], kind, dt, grade, v0, soc_pts, ocv_pts, ocv_k, nodes, w,
                              stats[0], stats[1], out[i], tabs, tabled, act, state[0], state[1],
                              start[i])
    return out, codes, start


def steady_from(ref: np.ndarray) -> int:
    """First step from which the reference stays constant (where a settled state may be skipped)."""
    changes = np.flatnonzero(ref != ref[-1])
    return int(changes[-1]) + 1 if changes.size else 0


def _forward(params, kind, scen, soc_pts, ocv_pts, tabs, tabled, start=None):
    """The forward kernel's (outputs, codes), each design from its `start` row if given."""
    out, codes, _ = K.simulate_batch(
        params, kind, scen.speed_ref_mps, scen.dt_s, scen.grade_rad, scen.speed_init_mps,
        scen.full_demand, soc_pts, ocv_pts, 0, 1, tabs, tabled, steady_from(scen.speed_ref_mps),
        start)
    return out, codes


def simulate_scenario(params, kind, scen, soc_pts, ocv_pts, tabs,
                      tabled) -> tuple[np.ndarray, np.ndarray]:
    """One scenario on the fast path: (outputs, codes) in the forward kernel's layout.

    Tracked traces (cycles, grade holds) take the quasi-static pass when the batch shares its
    trajectory parameters; the designs it flags, and every other scenario, run forward.
    """
    shared = (params[:, TRAJECTORY_PARAMS] == params[0, TRAJECTORY_PARAMS]).all()
    if scen.full_demand or scen.kind == "max_speed" or not shared:
        return _forward(params, kind, scen, soc_pts, ocv_pts, tabs, tabled)
    m_ratio = moving_masses(params) / params[0, P.vehicle_mass_kg]
    node = np.floor((m_ratio - 1.0) / NODE_STEP)
    out = np.empty((len(params), len(OUTPUTS)))
    codes = np.empty(len(params), dtype=np.int64)
    start = np.empty((len(params), len(K.START)))
    for g in np.unique(node):
        rows = np.flatnonzero(node == g)
        m_a, m_b = (params[0, P.vehicle_mass_kg] * (1.0 + NODE_STEP * x) for x in (g, g + 1))
        out[rows], codes[rows], start[rows] = cycle_batch(
            params[rows], kind, scen.speed_ref_mps, scen.dt_s, scen.grade_rad,
            scen.speed_init_mps, soc_pts, ocv_pts, m_a, m_b, tabs, bool(tabled))
    redo = np.flatnonzero(codes == NEEDS_FORWARD)
    if redo.size:
        out[redo], codes[redo] = _forward(params[redo], kind, scen, soc_pts, ocv_pts, tabs,
                                          tabled, start[redo])
    return out, codes
