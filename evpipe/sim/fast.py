"""The fast path (`sim.path: fast`): the same model, evaluated with what a followable trace gives.

While a design's drive envelope never binds, the forward kernel's speed obeys
v' = a_cmd - F_res(v) / m_eff (the PID, anti-windup and standstill hold included): it depends on
the design only through its moving mass m_eff. Node trajectories on a grid of m_eff (5 % of the
vehicle mass apart) carry every design by linear interpolation in 1 / m_eff between the two
around it (off by at most 3e-9 m/s over NEDC). With the speed known, every step of a design is a
recurrence-free quasi-static pass: demand torque, check against precomputed envelope bounds,
regen limit, electrical powers; the SoC moves once per block of steps at the block's OCV. As in
the forward kernel, designs run in groups of W in lock-step, their variables in one flat buffer,
so that the loops over a group's designs vectorise; only the rare exact envelope evaluations run
one design at a time. Standstill steps without demand are dropped (unless an auxiliary load
draws power there).

A design whose demand reaches its drive envelope cannot follow the trajectory from there on: the
pass hands it over to the forward kernel at the start of an earlier block of steps (at least
HANDOVER_STEPS before the first step that binds), with its state there: the trajectory's speed,
PID integral, the pass's SoC, energy flows and peak power, the trajectory's tracking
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
    ocv_segment,
    ocv_slopes,
    open_circuit_v,
    soc_after,
)
from evpipe.components.controller import (
    braking_saturated,
    integrated,
    loop_input,
    regen_fade,
    tracking_consts,
    tracking_step,
)
from evpipe.components.transmission import shaft_torque_nm, wheel_force_n
from evpipe.components.vehicle import kinetic_energy_j, road_load_n, speed_after_mps
from evpipe.sim import kernel as K
from evpipe.sim.kernel import H, W
from evpipe.sim.layout import OUTPUTS, O, P, layout
from evpipe.sim.step import (
    FAIL_DEPLETED,
    FAIL_POWER,
    FAIL_SOC_MIN,
    FLOWS,
    add_flows,
    drive_limit_nm,
    electric_draw,
    envelope_span_rad_s,
    flows_to_outputs,
    loads_of,
    moving_masses,
    regen_limit_nm,
    regen_speed_mps,
    step_flows_w,
    step_peak_w,
    traction_limit_nm,
    traction_nm,
)

PATHS = ("fast", "forward")
#: Code of a design the quasi-static pass cannot finish (its drive envelope binds): the forward
#: kernel takes it on from its hand-over state.
NEEDS_FORWARD = -1
HANDOVER_STEPS = 10  # a design is handed over at least this many active steps before it binds
BLOCK = 64  # active steps per SoC/OCV update
# Node trajectories sit at m_eff = M (1 + NODE_STEP g): a design interpolates between the two
# around it, so its result does not depend on the rest of the batch. On a 5 % grid a batch of
# similar designs shares one or two node pairs: fewer trajectories and calls, fuller threads.
NODE_STEP = 0.05
DRIVE_MARGIN = 1e-3  # a demand within this fraction of the drive envelope goes forward
NG = 24  # motor-speed cells of the envelope bounds
# The lane loops run over the live lanes rounded up to a multiple of PAD, the float64 vector
# width of AVX2, so that no live lane falls to the vector loop's scalar remainder (the lanes
# past the live ones compute what they hold, unused).
PAD = 4
SOC_BAND = 0.05  # SoC half-width over which the envelope bounds hold
# Parameters that shape the node trajectory besides m_eff: they must be equal across the batch.
TRAJECTORY_PARAMS = (P.vehicle_mass_kg, P.vehicle_frontal_area_m2, P.vehicle_drag_coefficient,
                     P.vehicle_rolling_coefficient, P.vehicle_air_density_kg_m3,
                     P.vehicle_gravity_mps2, P.controller_kp_per_s, P.controller_ki_per_s2,
                     P.controller_kd, P.controller_brake_decel_max_mps2)
# Node statistics of a trajectory, interpolated per design like the speeds.
(S_MAXERR, S_SSE, S_NERR, S_VMAX, S_VEND) = range(5)
# A node trajectory's state at the start of each step: PID integral, and the tracking statistics
# of the steps before (largest error, sum of squared errors, top speed so far).
(N_INTEG, N_MAXERR, N_SSE, N_VMAX) = range(4)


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
    tc = tracking_consts(p[P.controller_kp_per_s], p[P.controller_ki_per_s2],
                         p[P.controller_kd], dt)
    brake_max = p[P.controller_brake_decel_max_mps2]
    inv_m_eff, inv_dt = 1.0 / m_eff, 1.0 / dt
    n = ref.shape[0] - 1
    v, integ = v0, 0.0
    max_err = sse = 0.0
    v_max = v0
    for k in range(n):
        speed[k] = v
        state[N_INTEG, k], state[N_MAXERR, k] = integ, max_err
        state[N_SSE, k], state[N_VMAX, k] = sse, v_max
        err = ref[k] - v
        f_res = road_load_n(v, f_static, aero_k)
        rise = ref[k + 1] - ref[k]
        a_cmd, integ_end = tracking_step(tc, err, integ,
                                         loop_input(rise, inv_dt, f_res, inv_m_eff, v), inv_dt,
                                         brake_max)
        accel_cmd[k] = a_cmd
        v_new = speed_after_mps(v, dt, m_eff * a_cmd - f_res, inv_m_eff)
        integ = integrated(integ, integ_end, braking_saturated(a_cmd, brake_max, err),
                           v_new == 0.0, err, rise, dt)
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


#: The pass's per-lane variables: the forward kernel's (same offsets, so its lane accessors and
#: `_load` serve here), then the design's interpolation weight, the block's charge, the block's
#: lower bounds of the drive and regen envelopes and the SoC band of the envelope tables.
PASS_VARS = K.LANE_VARS + ("w", "charge", "drive_lb", "regen_lb", "soc_lo", "soc_hi")
Q = layout("Q", PASS_VARS, stride=W, module=__name__)
FLOWS_AT = int(Q[FLOWS[0]])


@njit(cache=True, error_model="numpy", inline="always")
def _demand(S, T, F, nl, nv, nodes, b0, b1, dt):
    """Demand torque of lanes 0..nv-1 at the block's steps b0..b1-1 (the vectorised loop over
    lanes), into T (a row per step); F flags the live lanes (0..nl-1) whose demand exceeds the
    block's drive bound or, braking, its regen bound. Returns how many are flagged."""
    n_exact = 0
    for q in range(b0, b1):
        n0, n1, n4, n5 = nodes[0, q], nodes[1, q], nodes[4, q], nodes[5, q]
        t_q, f_q = T[q - b0], F[q - b0]
        for l in range(nv):
            w = S[Q.w + l]
            v = n0 + w * n1
            gc = K._lane_gear(S, l)
            wm = gc.k_g * v
            f_dem = S[Q.m_eff + l] * (n4 + w * n5)
            t_req = shaft_torque_nm(gc, f_dem) + S[Q.b_visc + l] * wm
            v_rg = regen_speed_mps(v, f_dem, road_load_n(v, S[Q.f_static + l], S[Q.aero_k + l]),
                                   dt, S[Q.inv_m_eff + l])
            fade = regen_fade(v_rg, S[Q.inv_fade + l])
            # (& and |, not `and` and `or`: no branches in the vector loop)
            exact = (l < nl) & ((t_req > S[Q.drive_lb + l])
                                | ((t_req < 0.0) & (-t_req > S[Q.regen_lb + l] * fade)))
            t_q[l] = t_req
            f_q[l] = 1.0 if exact else 0.0
            n_exact += exact
    return n_exact


@njit(cache=True, error_model="numpy", inline="always")
def _cell(wm, inv_dw):
    """The motor-speed cell of the envelope bounds holding motor speed wm (`envelope_bounds`)."""
    return min(int(wm * inv_dw) + 1, NG)


@njit(cache=True, error_model="numpy")
def _exact(S, l, p, kind, n0, n1, a_cmd, dt, tabs, tables, inv_dw, t_q):
    """The envelope check of lane l's demand t_q[l] (acceleration demand a_cmd) against its
    motor-speed cell's bounds, then the exact envelopes: True when the drive envelope binds;
    else the motor torque in t_q[l]."""
    w, voc = S[Q.w + l], S[Q.voc + l]
    v = n0 + w * n1
    gc = K._lane_gear(S, l)
    wm = gc.k_g * v
    drag_nm = S[Q.b_visc + l] * wm
    t_req = t_q[l]
    f_res = road_load_n(v, S[Q.f_static + l], S[Q.aero_k + l])
    if t_req > tables[0, _cell(wm, inv_dw)]:
        t_max = min(drive_limit_nm(p, kind, wm, voc, tabs),
                    traction_nm(gc, S[Q.m_eff + l], S[Q.a_trac + l], f_res, drag_nm))
        return t_req > t_max * (1.0 - DRIVE_MARGIN)
    if t_req < 0.0:
        v_rg = regen_speed_mps(v, S[Q.m_eff + l] * a_cmd, f_res, dt, S[Q.inv_m_eff + l])
        wm_rg = gc.k_g * v_rg
        fade = regen_fade(v_rg, S[Q.inv_fade + l])
        if -t_req > tables[1, _cell(wm_rg, inv_dw)] * fade:
            t_q[l] = max(t_req, -regen_limit_nm(p, kind, wm_rg, voc, S[Q.soc + l], tabs) * fade)
    return False


@njit(cache=True, error_model="numpy", inline="always")
def _electric(S, T, nv, kind, dt, inv_dt, nodes, b0, b1, tabs, tabled):
    """Electrical side of lanes 0..nv-1 at the block's steps b0..b1-1, motor torque from T (the
    vectorised loop over lanes): book their charge, flows and peak power."""
    for q in range(b0, b1):
        n0, n1, n2, n3 = nodes[0, q], nodes[1, q], nodes[2, q], nodes[3, q]
        t_q = T[q - b0]
        for l in range(nv):
            w = S[Q.w + l]
            v, v_new = n0 + w * n1, n2 + w * n3
            gc, m, pc = K._lane_gear(S, l), K._lane_motor(S, l, kind), K._lane_pack(S, l)
            t_em, voc, aux = t_q[l], S[Q.voc + l], S[Q.aux + l]
            drag_nm = S[Q.b_visc + l] * (gc.k_g * v)
            f_res = road_load_n(v, S[Q.f_static + l], S[Q.aero_k + l])
            f_motor = wheel_force_n(gc, t_em - drag_nm)
            wm_mid = gc.k_g * (0.5 * (v + v_new))
            p_motor, p_term, _, _, current = electric_draw(
                m, pc, tabs, S[Q.eta_inv + l], S[Q.inv_eta_inv + l], aux, t_em, wm_mid, voc,
                tabled)
            S[Q.charge + l] += current * dt
            flows = step_flows_w(voc, current, p_term, aux, p_motor, t_em, drag_nm, f_motor,
                                 wm_mid, v, v_new, inv_dt, S[Q.m_eff + l], S[Q.roll_n + l],
                                 S[Q.grade_n + l], f_res)
            add_flows(S, FLOWS_AT + l, W, flows, dt)
            p_step = step_peak_w(m, pc, tabs, S[Q.eta_inv + l], S[Q.inv_eta_inv + l], aux, t_em,
                                 gc.k_g * v_new, voc, p_term, False, tabled)
            S[Q.p_peak + l] = max(S[Q.p_peak + l], p_step)


@njit(cache=True, error_model="numpy")
def _electric_lanes(S, T, nv, kind, dt, inv_dt, nodes, b0, b1, tabs, tabled):
    """`_electric`, one vector loop with the table lookups and one without."""
    if tabled:
        _electric(S, T, nv, kind, dt, inv_dt, nodes, b0, b1, tabs, True)
    else:
        _electric(S, T, nv, kind, dt, inv_dt, nodes, b0, b1, tabs, False)


@njit(cache=True, error_model="numpy")
def _block_start(S, l, p, kind, grade, soc_pts, ocv_pts, ocv_k, tables, tabs, v_range, inv_dw):
    """Lane l at a block's start: its OCV, envelope tables (refreshed when the SoC left their
    band) and the block's bounds, the lowest over the cells its speeds span (`v_range`: the
    block's smallest and largest node speed and node difference; one cell wider each side, for
    round-off)."""
    soc = S[Q.soc + l]
    j = ocv_segment(soc, soc_pts, int(S[Q.seg_j + l]))
    S[Q.seg_j + l] = j
    S[Q.voc + l] = open_circuit_v(soc, p[P.battery_n_series], soc_pts, ocv_pts, ocv_k, j)
    if not S[Q.soc_lo + l] <= soc <= S[Q.soc_hi + l]:
        soc_lo, soc_hi = max(soc - SOC_BAND, 0.0), min(soc + SOC_BAND, 1.0)
        S[Q.soc_lo + l], S[Q.soc_hi + l] = soc_lo, soc_hi
        envelope_bounds(p, kind, grade, soc_lo, soc_hi, soc_pts, ocv_pts, ocv_k, tables[0],
                        tables[1], tabs)
    w, k_g = S[Q.w + l], S[Q.k_g + l]
    v_lo = v_range[0] + min(w * v_range[2], w * v_range[3])
    v_hi = v_range[1] + max(w * v_range[2], w * v_range[3])
    c_lo = max(int(k_g * v_lo * inv_dw), 0)
    c_hi = min(int(k_g * v_hi * inv_dw) + 2, NG)
    S[Q.drive_lb + l] = tables[0, c_lo:c_hi + 1].min()
    S[Q.regen_lb + l] = tables[1, c_lo:c_hi + 1].min()
    S[Q.charge + l] = 0.0


@njit(cache=True, error_model="numpy")
def _block_end(S, l):
    """Lane l's SoC after its block's charge; its failure code (0: none)."""
    charge = S[Q.charge + l]
    if not math.isfinite(charge):
        return FAIL_POWER
    soc = soc_after(S[Q.soc + l], charge, 1.0, S[Q.inv_capacity_as + l])
    S[Q.soc + l] = soc
    if soc <= 0.0:
        return FAIL_DEPLETED
    if soc <= S[Q.soc_min + l]:
        return FAIL_SOC_MIN
    return 0


@njit(cache=True, error_model="numpy")
def _cycle_group(params, w, kind, dt, grade, v0, soc_pts, ocv_pts, ocv_k, nodes, v_range,
                 stats_a, stats_b, out, tabs, tabled, act, state_a, state_b, start):
    """Quasi-static pass of up to W designs in lock-step along their interpolated trajectories;
    fill `out`, return their codes.

    Per block of steps: the demands of every lane (`_demand`), the exact envelopes where a
    demand passes the block's bounds (scalar code, rare), the electrical side (`_electric`). A
    design that binds or fails leaves the live lanes at the block's end (`_drop`), so that the
    vector loops run over live lanes only.

    `nodes` rows: speed at step start, its node difference, speed at step end, its difference,
    acceleration demand, its difference (active steps only, the steps `act`); `v_range`: per
    block of steps, the smallest and largest of the first two (`_block_start`); w: each design's
    interpolation weight. A design that binds gets NEEDS_FORWARD and, in `start`, its hand-over
    state (`kernel.START`) at the start of a block of steps before it binds (`_hand_over`).
    """
    n, n_act = params.shape[0], nodes.shape[1]
    S = np.zeros(len(PASS_VARS) * W)
    tables = np.empty((n, 2, NG + 1))  # envelope bounds per motor-speed cell, drive and regen
    # The state at the start of this block and of the one before, where a design is handed
    # over: SoC, peak power, then the flows.
    snap = np.zeros((n, 2, 2 + len(FLOWS)))
    inv_dw = np.empty(n)
    who = np.arange(n)  # the design in each lane
    for l in range(W):  # lanes past the designs compute a copy of the last, unused
        K._load(S, l, params[min(l, n - 1)], kind, grade, v0, dt, soc_pts, ocv_pts, ocv_k)
    for l in range(n):
        S[Q.seg_j + l] = ocv_segment(S[Q.soc + l], soc_pts, 0)
        S[Q.w + l], S[Q.soc_lo + l], S[Q.soc_hi + l] = w[l], 1.0, 0.0
        inv_dw[l] = NG / envelope_span_rad_s(params[l])
        snap[l, :, 0] = params[l, P.battery_soc_init]
    inv_dt = 1.0 / dt
    codes = np.zeros(n, dtype=np.int64)
    snap_at = np.zeros(2, np.int64)
    nl = n  # lanes 0..nl-1 are live
    T, F = np.empty((BLOCK, W)), np.empty((BLOCK, W))  # per step: motor torque, exact flag
    bound = np.zeros(W, dtype=np.bool_)  # lanes that bind in this block
    for b0 in range(0, n_act, BLOCK):
        snap_at[0], snap_at[1] = snap_at[1], b0
        for l in range(nl):
            snap[l, 0] = snap[l, 1]
            snap[l, 1, 0], snap[l, 1, 1] = S[Q.soc + l], S[Q.p_peak + l]
            for i in range(len(FLOWS)):
                snap[l, 1, 2 + i] = S[FLOWS_AT + i * W + l]
            _block_start(S, l, params[who[l]], kind, grade, soc_pts, ocv_pts, ocv_k, tables[l],
                         tabs, v_range[:, b0 // BLOCK], inv_dw[l])
        # The block's demands, then the exact envelopes of the flagged (step, lane) in step
        # order (a lane that binds is handed over there), then the electrical side of every
        # step: a lane handed over books the rest of the block, unused, and is dropped after.
        b1, nv = min(b0 + BLOCK, n_act), -(-nl // PAD) * PAD
        bound[:] = False
        if _demand(S, T, F, nl, nv, nodes, b0, b1, dt):
            for q in range(b0, b1):
                for l in range(nl):
                    d = who[l]
                    if F[q - b0, l] > 0.0 and not bound[l] and _exact(
                            S, l, params[d], kind, nodes[0, q], nodes[1, q],
                            nodes[4, q] + w[d] * nodes[5, q], dt, tabs, tables[l], inv_dw[l],
                            T[q - b0]):
                        k = 1 if q - b0 >= HANDOVER_STEPS else 0
                        _hand_over(params[d], v0, nodes, w[d], act, state_a, state_b, snap_at[k],
                                   snap[l, k, 0], snap[l, k, 1], snap[l, k, 2:], start[d])
                        codes[d], bound[l] = NEEDS_FORWARD, True
        _electric_lanes(S, T, nv, kind, dt, inv_dt, nodes, b0, b1, tabs, tabled)
        for l in range(nl - 1, -1, -1):
            if not bound[l]:
                codes[who[l]] = _block_end(S, l)
            if bound[l] or codes[who[l]] != 0:
                nl = _drop(S, l, nl, who, tables, snap, inv_dw)
        if nl == 0:
            break
    for l in range(nl):
        _results(S, l, w[who[l]], v0, stats_a, stats_b, out[who[l]])
    return codes


@njit(cache=True, error_model="numpy")
def _drop(S, l, nl, who, tables, snap, inv_dw):
    """Take lane l out of the nl live lanes (the last one moves into it): the live lanes stay
    0..nl-2, so the vector loops run over live lanes only. Returns nl - 1."""
    last = nl - 1
    for x in range(len(PASS_VARS)):
        S[x * W + l] = S[x * W + last]
    tables[l], snap[l], inv_dw[l], who[l] = tables[last], snap[last], inv_dw[last], who[last]
    return last


@njit(cache=True, error_model="numpy")
def _results(S, l, w, v0, stats_a, stats_b, out):
    """Lane l's results in the OUTPUTS layout, its tracking statistics interpolated (weight w)."""
    stat = stats_a + w * (stats_b - stats_a)
    out[:] = 0.0
    flows_to_outputs(S, FLOWS_AT + l, W, out)
    out[O.max_abs_error_mps], out[O.sum_sq_error] = stat[S_MAXERR], stat[S_SSE]
    out[O.n_error], out[O.soc_end] = stat[S_NERR], S[Q.soc + l]
    out[O.p_terminal_peak_w] = S[Q.p_peak + l]
    out[O.v_max_reached_mps], out[O.v10_mps], out[O.t_100kmh_s] = stat[S_VMAX], math.nan, \
        math.nan
    m_eff = S[Q.m_eff + l]
    out[O.ke_start_j] = kinetic_energy_j(m_eff, v0)
    out[O.ke_end_j] = kinetic_energy_j(m_eff, stat[S_VEND])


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
    start[H.integ] = st[N_INTEG]
    start[H.p_peak], start[H.max_err], start[H.sse] = p_peak, st[N_MAXERR], st[N_SSE]
    start[H.n_err], start[H.v_max_reached] = k, st[N_VMAX]
    for i in range(len(FLOWS)):
        start[H.e_chemical_j + i] = acc[i]  # FLOWS order


@njit(cache=True, error_model="numpy")
def _block_ranges(nodes):
    """Per block of steps, the smallest and largest node speed and node difference (nodes rows
    0 and 1): serial code, which the parallel caller would split into a parallel region per
    reduction."""
    n_blocks = (nodes.shape[1] + BLOCK - 1) // BLOCK
    v_range = np.empty((4, n_blocks))
    for b in range(n_blocks):
        v_a, dv = nodes[0, b * BLOCK:(b + 1) * BLOCK], nodes[1, b * BLOCK:(b + 1) * BLOCK]
        v_range[0, b], v_range[1, b], v_range[2, b], v_range[3, b] = \
            v_a.min(), v_a.max(), dv.min(), dv.max()
    return v_range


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
    state = np.empty((2, 4, n_steps))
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
    v_range = _block_ranges(nodes)
    ocv_k = ocv_slopes(soc_pts, ocv_pts)
    out = np.zeros((n, len(OUTPUTS)))
    codes = np.zeros(n, dtype=np.int64)
    start = np.zeros((n, len(K.START)))
    w = (u - u_lo) / (u_hi - u_lo)
    for g in prange((n + W - 1) // W):
        lo, hi = g * W, min(g * W + W, n)
        codes[lo:hi] = _cycle_group(params[lo:hi], w[lo:hi], kind, dt, grade, v0, soc_pts,
                                    ocv_pts, ocv_k, nodes, v_range, stats[0], stats[1],
                                    out[lo:hi], tabs, tabled, act, state[0], state[1],
                                    start[lo:hi])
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
