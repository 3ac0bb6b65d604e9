"""The forward-facing, fixed-step simulation kernel: N designs over one speed trace.

Free of I/O and of Python work per step. Designs run in groups of W in lock-step: the loop over
a group's designs is innermost and free of loops, calls and indirect loads, so LLVM vectorises
it (several designs per SIMD instruction). All per-design numbers of a group live in one flat
buffer `S`, variable x of lane l at `S[L.x + l]` (the `LANE_VARS` layout, offsets multiples of
W): one array with constant offsets is what lets LLVM prove the lanes independent. Constants the
step would divide by are stored as reciprocals. What cannot vectorise runs in short scalar
loops, only when needed: moving a design to its next OCV table segment, advancing a settled
design, or one creeping towards its top speed at its drive envelope, in closed form (fast path;
`_creep`), sub-stepping a step that nears the drive envelope's zero speed or in which the
controller saturates or leaves saturation (`_substeps`), and recording traces.

Each step (its physics from `evpipe/sim/step.py` and the components): the PID demand (the
step's mean, from the loop's exact step, `controller.tracking_step`), the drive envelope at the
step's end speed where it falls steeply (linearised along its secant, `envelope_at_end_nm`) and
at its mid speed where it is gentle, the regen envelope at the braking step's mid speed, the
torque and force split, the speed update, then the electrical side at the step's mean speed, so
that every energy flow is accounted for exactly (`step_flows_w`), and the step's peak power
(`step_peak_w`). A step at standstill with nothing demanded changes nothing; when every design
of a group is in such a step on a zero reference, the group jumps to the step before the next
non-zero reference sample (exact: the skipped steps would add zeros).

A design may also be taken on at a later step from a given state (a `START` row: the fast path
hands over a design there, `fast.py`). Such designs run sorted by that step, in groups whose
steps lie close together (`group_bounds`); a group begins at its earliest, and each of its
designs sleeps (is not live) until its own step comes.
"""

import math

import numpy as np
from numba import njit, prange

from evpipe.components.battery import (
    PackConsts,
    current_for_power_a,
    ocv_segment,
    ocv_slopes,
    segment_ocv_v,
    soc_after,
)
from evpipe.components.controller import (
    TrackingConsts,
    braking_saturated,
    drive_saturated,
    integrated,
    inv_fade_speed,
    loop_input,
    regen_fade,
    tracking_consts,
    tracking_step,
)
from evpipe.components.motor import (
    MotorConsts,
    past_zero_torque,
)
from evpipe.components.transmission import GearConsts, shaft_torque_nm, wheel_force_n
from evpipe.components.vehicle import kinetic_energy_j, road_load_n, speed_after_mps
from evpipe.sim.layout import OUTPUTS, TRACES, O, P, T, layout
from evpipe.sim.step import (
    FAIL_POWER,
    FLOWS,
    KMH_100,
    V10_S,
    add_flows,
    drive_nm,
    electric_draw,
    envelope_at_end_nm,
    envelope_secant,
    fall_unseen,
    flows_to_outputs,
    gear_of,
    loads_of,
    motor_of,
    moving_mass_of,
    pack_of,
    reach_mps,
    regen_nm,
    regen_speed_mps,
    speed_at_mps,
    split_torque_nm,
    state_failure,
    step_flows_w,
    step_peak_w,
    taper_secant,
    terminal_speed_mps,
    time_at_s,
    traction_nm,
    viscous_of,
)

# A state counts as settled when the controller is frozen and the speed changes by less than
# STEADY_UP_MPS2 up or STEADY_DOWN_MPS2 down (the slow fade of a power limit as the SoC falls).
STEADY_UP_MPS2, STEADY_DOWN_MPS2 = 1e-6, 1e-3
STEADY_STEPS = 20  # ... for this many steps in a row (a limit cycle at an envelope is not settled)
STEADY_ERR = 1e-7  # m/s: a tracking error this small leaves the PID integrator frozen
SKIP_SOC = 0.002  # largest SoC change advanced in one closed-form step
NEVER = 1 << 62  # steady_from that disables the closed-form advance
SUBSTEPS = 16  # sub-steps of a step that nears the drive envelope's zero speed (a power of 2)
SWITCH_SUBSTEPS = 4  # ... of a step in which the controller saturates or leaves saturation
# A lane held at its drive envelope on the tail for STEADY_STEPS steps creeps towards its top
# speed (or sits at a steep fall of the envelope in a cycle of steps): `_creep` advances it in
# closed form by as many steps as keep the estimated error of its speed below CREEP_DV_MPS
# (shared out over the steps left), at least CREEP_MIN_STEPS; if none qualify, the lane steps
# CREEP_BACKOFF steps before it tries again.
CREEP_DV_MPS = 2e-4
CREEP_MIN_STEPS = 50
CREEP_BACKOFF = 200
CREEP_PROBE_MPS = 1e-3  # speed offset of the net force's slope
CREEP_PROBE_S = 10.0  # time over which the OCV's drift is probed
CREEP_SETTLED = 20.0  # time constants after which an advance ends on the balance of forces


W = 16  # designs per group
# The per-lane variables of S: design constants (the gear's, motor's and pack's as their
# namedtuples name them; reciprocals where the step divides), state, the accumulated flows
# (contiguous, in FLOWS order) and tracking statistics, the step-crossing records of V10 and
# t_0-100, the last step (for traces), the sub-step and closed-form flags and whether the
# controller saturated in the last step.
LANE_VARS = (
    GearConsts._fields + MotorConsts._fields[1:] + PackConsts._fields
    + ("m_eff", "inv_m_eff", "f_static", "roll_n", "grade_n", "aero_k", "eta_inv",
       "inv_eta_inv", "mod_max", "b_visc", "brake_max", "inv_fade", "ns", "aux", "a_trac")
    + tuple("pid_" + f for f in TrackingConsts._fields)  # a step's, then the two sub-steps'
    + tuple("pid_sub_" + f for f in TrackingConsts._fields)
    + tuple("pid_sw_" + f for f in TrackingConsts._fields)
    + ("v", "soc", "integ", "calm", "live", "code", "step", "seg_lo", "seg_hi",
       "seg_slope", "seg_pt", "seg_ocv", "seg_j", "voc", "v_prev",
       "t_env_prev", "secant_dt", "secant_dv", "creep")
    + FLOWS + ("max_err", "sse", "n_err", "p_peak", "v_max_reached")
    + ("v10_at", "v10_v0", "v10_v1", "v10_h", "t100_at", "t100_v0", "t100_v1", "t100_h")
    + ("tr_v", "tr_current", "tr_p_term", "tr_t_em", "tr_wm", "did", "sub", "jump", "sat")
)
#: Offset of each lane variable in S (lane l of variable x at S[L.x + l]).
L = layout("L", LANE_VARS, stride=W, module=__name__)
FLOWS_AT = int(L[FLOWS[0]])  # where the flows start
#: A design's state at a later step, from which the forward kernel takes it on (the fast path
#: hands over a design there): the step, then the lane variables of these names.
START = ("step", "v", "integ", "soc", "p_peak", "max_err", "sse", "n_err",
         "v_max_reached") + FLOWS
H = layout("H", START, module=__name__)
START_AT = tuple(int(L[name]) for name in START)  # their offsets in S


@njit(cache=True, error_model="numpy", inline="always")
def _lane_gear(S, l):
    return GearConsts(S[L.k_g + l], S[L.kge + l], S[L.kg_per_eta + l], S[L.inv_kge + l],
                      S[L.eta_per_kg + l])


@njit(cache=True, error_model="numpy", inline="always")
def _lane_motor(S, l, kind):
    return MotorConsts(kind, S[L.pmax + l], S[L.cmax + l], S[L.wmax + l], S[L.inv_band + l],
                       S[L.emf + l], S[L.r + l], S[L.x_per_wm + l], S[L.t_iph + l], S[L.k + l],
                       S[L.inv_2k + l])


@njit(cache=True, error_model="numpy", inline="always")
def _lane_pack(S, l):
    return PackConsts(S[L.r_pack + l], S[L.inv_r_pack + l], S[L.inv_2r + l],
                      S[L.i_dis_max + l], S[L.v_min + l], S[L.i_chg_max + l], S[L.v_max + l],
                      S[L.inv_capacity_as + l], S[L.soc_min + l], S[L.soc_max + l],
                      S[L.eta + l], S[L.inv_eta + l], S[L.inv_energy_wh + l])


@njit(cache=True, error_model="numpy", inline="always")
def _lane_tracking(S, l, frac):
    """Lane l's `TrackingConsts` for a step (frac 1), or a sub-step of `_substeps` (frac
    1 / SUBSTEPS or 1 / SWITCH_SUBSTEPS)."""
    at = 0 if frac == 1.0 else (L.pid_sub_e_e - L.pid_e_e if frac * SUBSTEPS == 1.0
                                else L.pid_sw_e_e - L.pid_e_e)
    return TrackingConsts(S[L.pid_e_e + at + l], S[L.pid_e_i + at + l], S[L.pid_e_u + at + l],
                          S[L.pid_i_e + at + l], S[L.pid_i_i + at + l], S[L.pid_i_u + at + l])


@njit(cache=True, error_model="numpy", inline="always")
def _lane_ocv(S, l, soc):
    """Pack OCV of lane l at soc, on the lane's present table segment."""
    return segment_ocv_v(soc, S[L.ns + l], S[L.seg_slope + l], S[L.seg_pt + l],
                         S[L.seg_ocv + l])


@njit(cache=True, error_model="numpy", inline="always")
def _advance(S, lo, hi, kind, full_demand, k, ref_k, ref_next, ref_tail, dt, inv_dt, steady_from, n,
             chunks, tabs, tabled, frac):
    """One step of every live lane (the vectorised loop); count live, inert and off lanes.

    A lane is at its own step KL: ahead of k only once it advanced in closed form, which it may
    from `steady_from` on, where the reference is `ref_tail`. A lane settled there advances by as
    many steps as move its SoC by SKIP_SOC (the rest when it draws no current), at the current
    of the chunk's midpoint OCV, when that midpoint lies on the lane's OCV segment (one step
    otherwise); its speed moves on at the step's rate (a power limit's slow fade), so that the
    flows book the chunk's own change of kinetic energy. A lane held at its drive envelope there
    for STEADY_STEPS steps (and not settled) is deferred for the caller's closed form of the
    creep (`_creep`). Inert: out, or stood still through its step with no torque, no error and
    no demand left. Off: left its OCV segment, or deferred (the caller moves it on). Lanes
    lo..hi-1.

    `chunks` is a constant in each caller below. Without it (the vectorised loop), a lane
    settled on the tail is deferred: not committed, left for the caller to advance in closed
    form one lane at a time (computed in every lane, the closed form would cost a third of
    every step); so is a lane whose step nears the drive envelope's zero speed or switches the
    controller's saturation, for the caller's sub-steps. `frac`: the share of a step this call
    advances (1, or a sub-step's). `tabled`, also a constant, keeps the table lookups
    (efficiency map, battery efficiency against C-rate) in the copies that need them only.
    """
    n_live = n_inert = n_off = 0
    for l in range(lo, hi):
        live = S[L.live + l] > 0.0
        kl = S[L.step + l]
        tail = kl >= steady_from
        err_ref = ref_tail if tail else ref_k
        rise = 0.0 if tail else ref_next - ref_k  # the reference's rise over the (sub-)step
        m, pc, gc = _lane_motor(S, l, kind), _lane_pack(S, l), _lane_gear(S, l)
        eta_inv, inv_eta_inv = S[L.eta_inv + l], S[L.inv_eta_inv + l]
        v, soc, integ = S[L.v + l], S[L.soc + l], S[L.integ + l]
        aux = S[L.aux + l]
        voc = _lane_ocv(S, l, soc)
        err = err_ref - v
        wm, drag_nm, f_res, t_env, t_grip = _envelope(S, l, m, pc, gc, tabs, v, voc, tabled)
        d_t, d_v = envelope_secant(t_env, S[L.t_env_prev + l], v, S[L.v_prev + l],
                                   S[L.secant_dt + l], S[L.secant_dv + l])
        d_t, d_v = taper_secant(m, gc, t_env, wm, d_t, d_v)
        h1, inv_h1 = dt * frac, inv_dt / frac  # a step, or a sub-step of `_substeps`
        t_drive = envelope_at_end_nm(gc, t_env, d_t, d_v, drag_nm, f_res, h1, S[L.inv_m_eff + l])
        # On a gentle envelope (a power or current limit, or the corner into one from the torque
        # limit, which the secant has not seen yet) the step takes the motor's envelope at its
        # predicted mid speed, where its electrical side is evaluated (the midpoint rule); a
        # steep fall keeps the secant's backward Euler. The grip stays the start's: it bounds
        # the step's speed change against the road load the step applies.
        dv_mid = 0.5 * h1 * S[L.inv_m_eff + l] * (wheel_force_n(gc, t_drive - drag_nm) - f_res)
        t_mid = min(_motor_drive_nm(S, l, m, pc, tabs, gc.k_g * (v + max(dv_mid, 0.0)), voc,
                                    tabled), t_grip)
        gentle = fall_unseen(gc, t_mid - t_env, dv_mid, h1, S[L.inv_m_eff + l])  # (no branch)
        t_drive = t_mid if dv_mid > 0.0 and gentle else t_drive
        if full_demand:
            t_em = t_drive
            f_fb = 0.0
            frozen = saturated = True
            pushing = False
            integ_end = integ
        else:
            brake_max = S[L.brake_max + l]
            u = loop_input(rise, inv_h1, f_res, S[L.inv_m_eff + l], v)
            a_cmd, integ_end = tracking_step(_lane_tracking(S, l, frac), err, integ, u,
                                             inv_h1, brake_max)
            f_dem = S[L.m_eff + l] * a_cmd
            t_req = shaft_torque_nm(gc, f_dem) + drag_nm
            v_rg = regen_speed_mps(v, f_dem, f_res, h1, S[L.inv_m_eff + l])
            t_regen = regen_nm(m, pc, tabs, inv_eta_inv, gc.k_g * v_rg, voc, soc, aux, tabled) \
                * regen_fade(v_rg, S[L.inv_fade + l])
            t_em = split_torque_nm(t_req, t_drive, t_regen)
            pushing = drive_saturated(t_req, t_drive, err)
            saturated = pushing or braking_saturated(a_cmd, brake_max, err)
            f_fb = min(f_dem - wheel_force_n(gc, t_em - drag_nm), 0.0)
            frozen = saturated or abs(err) <= STEADY_ERR
        f_motor = wheel_force_n(gc, t_em - drag_nm)
        v_new = speed_after_mps(v, h1, f_motor + f_fb - f_res, S[L.inv_m_eff + l])
        integ = integrated(integ, integ_end, saturated, v_new == 0.0, err, rise, h1)
        wm_mid, wm_end = gc.k_g * (0.5 * (v + v_new)), gc.k_g * v_new
        p_motor, p_term, eta_b, inv_eta_b, current = electric_draw(
            m, pc, tabs, eta_inv, inv_eta_inv, aux, t_em, wm_mid, voc, tabled)
        settled = frozen and -STEADY_DOWN_MPS2 * h1 <= v_new - v <= STEADY_UP_MPS2 * h1
        calm = S[L.calm + l] + 1.0 if settled else 0.0
        steps = 1.0
        inv_cap = pc.inv_capacity_as
        settled_tail = tail and calm >= STEADY_STEPS
        # Held at the drive envelope: a count up, kept below 0 while backing off (`_creep`).
        creep = S[L.creep + l] + 1.0 if pushing else min(S[L.creep + l], 0.0)
        jump = tail and creep >= STEADY_STEPS and not settled_tail
        if chunks and settled_tail and frac == 1.0 and math.isfinite(current):
            rate = abs(current) * dt * inv_cap  # SoC change per step
            chunk = n - kl
            if rate > 0.0:
                chunk = min(chunk, max(math.floor(SKIP_SOC / rate), 1.0))
            soc_mid = soc_after(soc, current, 0.5 * (chunk * dt), inv_cap)
            if S[L.seg_lo + l] <= soc_mid < S[L.seg_hi + l]:
                steps = chunk
                voc = _lane_ocv(S, l, soc_mid)
                current = current_for_power_a(pc, p_term, voc, eta_b, inv_eta_b)
        h = steps * h1
        if chunks:  # a chunk carries the step's speed change on (a power limit's slow fade)
            v_new = v + steps * (v_new - v)
        # Commit (or keep the state of a lane that is out, fails or is deferred now). Every
        # store is unconditional, a select of the new or the kept value. Deferred lanes are
        # left to the caller: settled ones for the closed-form advance, those nearing the
        # drive envelope's zero speed or switching the controller's saturation for sub-steps.
        cliff = live and not chunks and past_zero_torque(m, gc.k_g * reach_mps(v, v_new),
                                                         S[L.mod_max + l] * voc * 0.5)
        # A step in which the controller saturates or leaves saturation changes its dynamics
        # within the step (the car stops or starts following its demand, the integrator
        # freezes or runs): it is sub-stepped too (SWITCH_SUBSTEPS), so that the switch falls
        # near its moment.
        switch = live and not chunks and not full_demand and saturated != (S[L.sat + l] > 0.0)
        sub = cliff or switch
        defer = live and (settled_tail or jump or sub) and not chunks
        ok = live and math.isfinite(current) and not defer
        soc_new = soc_after(soc, current, h, inv_cap) if ok else soc
        v_end = v_new if ok else v
        # The flows of a step that is not committed count 0 times; its current may be NaN.
        flows = step_flows_w(voc, current if ok else 0.0, p_term, aux, p_motor, t_em, drag_nm,
                             f_motor, wm_mid, v, v_new, inv_h1 / steps, S[L.m_eff + l],
                             S[L.roll_n + l], S[L.grade_n + l], f_res)
        add_flows(S, FLOWS_AT + l, W, flows, h if ok else 0.0)
        p_peak, max_err = S[L.p_peak + l], S[L.max_err + l]
        p_step = step_peak_w(m, pc, tabs, eta_inv, inv_eta_inv, aux, t_em, wm_end, voc, p_term,
                             full_demand or pushing, tabled)
        S[L.p_peak + l] = max(p_peak, p_step) if ok else p_peak
        S[L.max_err + l] = max(max_err, abs(err)) if ok else max_err
        n_steps = steps * frac if ok else 0.0  # in steps of dt
        S[L.sse + l] += err * err * n_steps
        S[L.n_err + l] += n_steps
        if full_demand:  # the step-crossing records of V10 and t_0-100 (see OUTPUTS)
            t0 = kl * dt
            at10 = ok and t0 < V10_S <= t0 + h  # V10 interpolates within this step (`_unload`)
            v10_at, v10_v0, v10_v1 = S[L.v10_at + l], S[L.v10_v0 + l], S[L.v10_v1 + l]
            S[L.v10_at + l] = t0 if at10 else v10_at
            S[L.v10_v0 + l] = v if at10 else v10_v0
            S[L.v10_v1 + l] = v_new if at10 else v10_v1
            S[L.v10_h + l] = h if at10 else S[L.v10_h + l]
            t100_at, t100_v0, t100_v1 = S[L.t100_at + l], S[L.t100_v0 + l], S[L.t100_v1 + l]
            at100 = ok and t100_at < 0.0 and v < KMH_100 <= v_new
            S[L.t100_at + l] = t0 if at100 else t100_at
            S[L.t100_v0 + l] = v if at100 else t100_v0
            S[L.t100_v1 + l] = v_new if at100 else t100_v1
            S[L.t100_h + l] = h if at100 else S[L.t100_h + l]
        S[L.tr_v + l], S[L.tr_current + l], S[L.tr_p_term + l], S[L.tr_t_em + l], \
            S[L.tr_wm + l] = v, current, p_term, t_em, wm
        S[L.v + l], S[L.soc + l] = v_end, soc_new
        integ0, calm0, voc0, v_max, code0 = S[L.integ + l], S[L.calm + l], S[L.voc + l], \
            S[L.v_max_reached + l], S[L.code + l]
        S[L.integ + l] = integ if ok else integ0
        v_prev0, t_env_prev0 = S[L.v_prev + l], S[L.t_env_prev + l]
        secant_dt0, secant_dv0 = S[L.secant_dt + l], S[L.secant_dv + l]
        S[L.v_prev + l] = v if ok else v_prev0
        S[L.t_env_prev + l] = t_env if ok else t_env_prev0
        S[L.secant_dt + l] = d_t if ok else secant_dt0
        S[L.secant_dv + l] = d_v if ok else secant_dv0
        S[L.calm + l] = calm if ok else calm0
        S[L.creep + l] = creep if live else S[L.creep + l]
        S[L.voc + l] = voc if live else voc0
        S[L.v_max_reached + l] = max(v_max, v_end)
        S[L.step + l] = kl + n_steps
        fail = float(state_failure(v_end, soc_new, pc.soc_min))
        code = fail if ok else (FAIL_POWER if live and not defer else code0)
        S[L.code + l] = code
        done = not (ok or defer) or code != 0 or kl + n_steps >= n
        S[L.live + l] = 0.0 if done else 1.0
        S[L.did + l] = 1.0 if ok else 0.0
        S[L.sub + l] = SUBSTEPS if cliff else (SWITCH_SUBSTEPS if switch else 0.0)
        S[L.jump + l] = 1.0 if defer and jump and not sub else 0.0
        S[L.sat + l] = (1.0 if saturated else 0.0) if ok else S[L.sat + l]
        n_live += not done
        n_off += defer or (ok and not S[L.seg_lo + l] <= soc_new < S[L.seg_hi + l])
        n_inert += not (ok or defer) or (v == 0.0 and v_new == 0.0 and t_em == 0.0 and err == 0.0
                                         and steps == 1.0 and kl == k and aux == 0.0)
    return n_live, n_inert, n_off


@njit(cache=True, error_model="numpy")
def _advance_lanes(S, nl, kind, full_demand, k, ref_k, ref_next, ref_tail, dt, inv_dt,
                   steady_from, n, tabs, tabled):
    """`_advance` of lanes 0..nl-1, vectorised; settled lanes and lanes nearing the envelope's
    zero speed are deferred (not committed).

    One vector loop per demand mode and table use: each drops the others' code (the PID and
    regen under full demand, the V10 and t_0-100 records otherwise, table lookups without them).
    """
    if tabled:
        if full_demand:
            return _advance(S, 0, nl, kind, True, k, ref_k, ref_next, ref_tail, dt, inv_dt,
                            steady_from, n, False, tabs, True, 1.0)
        return _advance(S, 0, nl, kind, False, k, ref_k, ref_next, ref_tail, dt, inv_dt,
                        steady_from, n, False, tabs, True, 1.0)
    if full_demand:
        return _advance(S, 0, nl, kind, True, k, ref_k, ref_next, ref_tail, dt, inv_dt,
                        steady_from, n, False, tabs, False, 1.0)
    return _advance(S, 0, nl, kind, False, k, ref_k, ref_next, ref_tail, dt, inv_dt, steady_from,
                    n, False, tabs, False, 1.0)


@njit(cache=True, error_model="numpy")
def _advance_one(S, l, kind, full_demand, k, ref_k, ref_next, ref_tail, dt, inv_dt, steady_from,
                 n, tabs, frac):
    """`_advance` of lane l alone over frac of a step, with the closed-form advance of a settled
    state (frac 1).

    Scalar code: the tables are looked up behind run-time tests (a batch without them reads
    factors of exactly 1), so one copy per demand mode serves every batch.
    """
    if full_demand:
        return _advance(S, l, l + 1, kind, True, k, ref_k, ref_next, ref_tail, dt, inv_dt,
                        steady_from, n, True, tabs, True, frac)
    return _advance(S, l, l + 1, kind, False, k, ref_k, ref_next, ref_tail, dt, inv_dt,
                    steady_from, n, True, tabs, True, frac)


@njit(cache=True, error_model="numpy")
def _substeps(S, l, nsub, kind, full_demand, k, ref_k, ref_next, ref_tail, dt, steady_from, n,
              tabs, soc_pts, ocv_pts, ocv_k):
    """Lane l's step in nsub equal sub-steps, on the reference interpolated over the step (the
    trace keeps the step's start): a step on the drive envelope that nears its zero speed
    (SUBSTEPS) resolves the fall there, and one in which the controller saturates or leaves
    saturation (SWITCH_SUBSTEPS) its switch, as steps of dt / nsub would."""
    frac, inv_dt = 1.0 / nsub, 1.0 / dt
    rise = (ref_next - ref_k) * frac
    _advance_one(S, l, kind, full_demand, k, ref_k, ref_k + rise, ref_tail, dt, inv_dt,
                 steady_from, n, tabs, frac)  # (a deferred lane is on its OCV segment)
    tr = (S[L.tr_v + l], S[L.tr_current + l], S[L.tr_p_term + l], S[L.tr_t_em + l],
          S[L.tr_wm + l])
    for j in range(1, nsub):
        if S[L.live + l] == 0.0:
            break
        if not S[L.seg_lo + l] <= S[L.soc + l] < S[L.seg_hi + l]:
            _set_segment(S, l, soc_pts, ocv_pts, ocv_k)
        _advance_one(S, l, kind, full_demand, k, ref_k + j * rise, ref_k + (j + 1) * rise,
                     ref_tail, dt, inv_dt, steady_from, n, tabs, frac)
    S[L.tr_v + l], S[L.tr_current + l], S[L.tr_p_term + l], S[L.tr_t_em + l], \
        S[L.tr_wm + l] = tr


@njit(cache=True, error_model="numpy", inline="always")
def _envelope(S, l, m, pc, gc, tabs, v, voc, tabled):
    """Lane l's drive envelope at speed v and OCV voc, the lower of the motor's and the grip's:
    motor speed, viscous drag torque, road load, the envelope's torque and the grip's."""
    wm = gc.k_g * v
    drag_nm = S[L.b_visc + l] * wm
    f_res = road_load_n(v, S[L.f_static + l], S[L.aero_k + l])
    t_grip = traction_nm(gc, S[L.m_eff + l], S[L.a_trac + l], f_res, drag_nm)
    return wm, drag_nm, f_res, min(_motor_drive_nm(S, l, m, pc, tabs, wm, voc, tabled), t_grip), \
        t_grip


@njit(cache=True, error_model="numpy", inline="always")
def _motor_drive_nm(S, l, m, pc, tabs, wm, voc, tabled):
    """Lane l's drive envelope at motor speed wm without the grip: the motor's limits and what
    the pack delivers through the inverter beside the auxiliary load [N.m]."""
    return drive_nm(m, pc, tabs, S[L.eta_inv + l], S[L.mod_max + l], wm, voc, S[L.aux + l],
                    tabled)


@njit(cache=True, error_model="numpy", inline="always")
def _on_envelope(S, l, m, pc, gc, tabs, v, voc):
    """Lane l held at its drive envelope at speed v and OCV voc: motor torque, viscous drag
    torque, motor force at the wheels and road load."""
    _, drag_nm, f_res, t_em, _ = _envelope(S, l, m, pc, gc, tabs, v, voc, True)
    return t_em, drag_nm, wheel_force_n(gc, t_em - drag_nm), f_res


@njit(cache=True, error_model="numpy")
def _net_force_n(S, l, m, pc, gc, tabs, v, voc):
    """Net force on lane l at its drive envelope [N]."""
    _, _, f_motor, f_res = _on_envelope(S, l, m, pc, gc, tabs, v, voc)
    return f_motor - f_res


@njit(cache=True, error_model="numpy")
def _draw(S, l, m, pc, tabs, t_em, wm, voc):
    """Motor power, terminal power and pack current of lane l at torque t_em and speed wm."""
    p_motor, p_term, _, _, current = electric_draw(m, pc, tabs, S[L.eta_inv + l],
                                                   S[L.inv_eta_inv + l], S[L.aux + l], t_em,
                                                   wm, voc, True)
    return p_motor, p_term, current


@njit(cache=True, error_model="numpy", inline="always")
def _creep_u(a0, lam, beta, t):
    """Speed gained in time t by v' = a0 - lam u + beta t (u the speed gained) [m/s]."""
    amp = a0 / lam - beta / (lam * lam)
    return amp * -math.expm1(-lam * t) + beta * t / lam


@njit(cache=True, error_model="numpy", inline="always")
def _creep_a(a0, lam, beta, t):
    """Acceleration at time t of v' = a0 - lam u + beta t [m/s^2]."""
    return (a0 - beta / lam) * math.exp(-lam * t) + beta / lam


@njit(cache=True, error_model="numpy")
def _creep(S, l, kind, n, dt, ref_tail, tabs):
    """Advance lane l, held at its drive envelope, in closed form; whether it did.

    Such a lane creeps towards its top speed (where the car is short of the reference), or sits
    at it in a cycle of steps where the envelope falls steeply (a voltage limit), never settled.

    Near its top speed the net force is linear in the speed and in the OCV, which falls at a
    steady rate: m v' = F0 + F_v u + F_t t with F_v the slope at the lane's speed and F_t the
    OCV's drift (both probed), a linear equation solved exactly (`_creep_u`). The advance spans
    as many steps as keep it on its OCV segment and its estimated speed error below its share
    of CREEP_DV_MPS: the linearisation's force error at the end, acting over the advance or the
    time constant, whichever is shorter (halved until it is, down to CREEP_MIN_STEPS). An
    advance over CREEP_SETTLED time constants from a car that has (all but) reached its top
    speed ends on the balance of forces (the car follows its falling top speed): where the
    linearisation misses it (the OCV moves a steep fall of the envelope), one Newton step there
    sets the end speed, and the error estimate is the next one's. The drive must stay saturated
    up to the advance's highest speed (a falling OCV may slow the car after a peak). Every flow
    is booked at the advance's time-mean speed and mid OCV over a pair of speeds around it that
    carry the kinetic energy's exact change, so the accounts balance, with the motor force that
    carries the road load and that change (on a steep envelope the torque follows from the
    balance of forces, not from the speed); the peak power is the larger of its ends'.
    """
    m, pc, gc = _lane_motor(S, l, kind), _lane_pack(S, l), _lane_gear(S, l)
    m_eff, inv_cap = S[L.m_eff + l], pc.inv_capacity_as
    v0, soc0, kl = S[L.v + l], S[L.soc + l], S[L.step + l]
    voc0 = _lane_ocv(S, l, soc0)
    t_em0, _, f_motor0, f_res0 = _on_envelope(S, l, m, pc, gc, tabs, v0, voc0)
    f0 = f_motor0 - f_res0
    f_v = (_net_force_n(S, l, m, pc, gc, tabs, v0 + CREEP_PROBE_MPS, voc0) - f0) / CREEP_PROBE_MPS
    _, p_term0, i0 = _draw(S, l, m, pc, tabs, t_em0, gc.k_g * v0, voc0)
    if not (f_v < 0.0 and i0 > 0.0):
        return False
    rate = i0 * inv_cap  # SoC per second
    voc_at = _lane_ocv(S, l, soc0 - rate * CREEP_PROBE_S)  # the segment's line, extended
    f_t = (_net_force_n(S, l, m, pc, gc, tabs, v0, voc_at) - f0) / CREEP_PROBE_S
    a0, lam, beta = f0 / m_eff, -f_v / m_eff, f_t / m_eff
    n_left = n - kl
    floor_soc = max(S[L.seg_lo + l], pc.soc_min)
    steps = min(n_left, math.floor((soc0 - floor_soc) / (rate * dt)) - 1.0)
    while True:
        if steps < CREEP_MIN_STEPS:
            return False
        t = steps * dt
        u_t = _creep_u(a0, lam, beta, t)
        voc_t = _lane_ocv(S, l, soc0 - rate * t)
        f_end = _net_force_n(S, l, m, pc, gc, tabs, v0 + u_t, voc_t)
        budget = CREEP_DV_MPS * steps / n_left
        if abs(f_end - (f0 + f_v * u_t + f_t * t)) / m_eff * min(t, 1.0 / lam) <= budget:
            break
        if lam * t >= CREEP_SETTLED and a0 <= lam * CREEP_DV_MPS:  # no rise left to miss
            f_want = m_eff * _creep_a(a0, lam, beta, t)
            f_v_end = (_net_force_n(S, l, m, pc, gc, tabs, v0 + u_t + CREEP_PROBE_MPS, voc_t)
                       - f_end) / CREEP_PROBE_MPS
            shift = (f_want - f_end) / f_v_end
            f_next = _net_force_n(S, l, m, pc, gc, tabs, v0 + u_t + shift, voc_t)
            if f_v_end < 0.0 and abs((f_want - f_next) / f_v_end) <= budget:
                u_t += shift
                break
        steps = math.floor(0.5 * steps)
    v_t, u_peak = v0 + u_t, max(u_t, 0.0)
    amp = a0 / lam - beta / (lam * lam)
    if beta < 0.0 and a0 > 0.0:  # the speed peaks where the OCV's drift overtakes the creep
        t_peak = -math.log(-beta / (lam * lam * amp)) / lam
        if t_peak < t:
            u_peak = max(_creep_u(a0, lam, beta, t_peak), u_t)
    v_peak = v0 + u_peak
    err_peak = ref_tail - v_peak
    t_env, drag_peak, _, _ = _on_envelope(S, l, m, pc, gc, tabs, v_peak, voc_t)
    f_res_peak = road_load_n(v_peak, S[L.f_static + l], S[L.aero_k + l])
    a_cmd, _ = tracking_step(_lane_tracking(S, l, 1.0), err_peak, S[L.integ + l],
                             loop_input(0.0, 1.0 / dt, f_res_peak, S[L.inv_m_eff + l], v_peak),
                             1.0 / dt, S[L.brake_max + l])
    if not drive_saturated(shaft_torque_nm(gc, m_eff * a_cmd) + drag_peak, t_env, err_peak):
        return False
    # The accounts at the time-mean speed and the mid OCV, with the motor force that carries the
    # road load there and the kinetic energy's change (on a steep envelope the torque follows
    # from the balance of forces, not from the speed).
    u_lin = _creep_u(a0, lam, beta, t)  # u_t less its Newton shift (grown over the advance)
    v_mean = (v0 + amp * (1.0 + math.expm1(-lam * t) / (lam * t)) + 0.5 * beta * t / lam
              + 0.5 * (u_t - u_lin))
    half = 0.25 * (v_t * v_t - v0 * v0) / v_mean  # v_mean -+ half: the kinetic energy's change
    voc_mid = _lane_ocv(S, l, soc0 - 0.5 * rate * t)
    wm = gc.k_g * v_mean
    drag_nm = S[L.b_visc + l] * wm
    f_res = road_load_n(v_mean, S[L.f_static + l], S[L.aero_k + l])
    t_em = shaft_torque_nm(gc, f_res + m_eff * 2.0 * half / t) + drag_nm
    f_motor = wheel_force_n(gc, t_em - drag_nm)
    p_motor, p_term, current = _draw(S, l, m, pc, tabs, t_em, wm, voc_mid)
    soc_t = soc_after(soc0, current, t, inv_cap)
    wm_t = gc.k_g * v_t
    f_end = road_load_n(v_t, S[L.f_static + l], S[L.aero_k + l]) \
        + m_eff * _creep_a(a0, lam, beta, t)
    t_end = shaft_torque_nm(gc, f_end) + S[L.b_visc + l] * wm_t
    _, p_term_t, current_t = _draw(S, l, m, pc, tabs, t_end, wm_t, voc_t)
    if not (math.isfinite(current) and math.isfinite(current_t)):
        return False
    add_flows(S, FLOWS_AT + l, W,
              step_flows_w(voc_mid, current, p_term, S[L.aux + l], p_motor, t_em, drag_nm,
                           f_motor, wm, v_mean - half, v_mean + half, 1.0 / t, m_eff,
                           S[L.roll_n + l], S[L.grade_n + l], f_res), t)
    S[L.p_peak + l] = max(S[L.p_peak + l], p_term0, p_term_t)
    S[L.max_err + l] = max(S[L.max_err + l], ref_tail - v0, ref_tail - v_t)
    S[L.sse + l] += (ref_tail - v_mean) ** 2 * steps
    S[L.n_err + l] += steps
    S[L.v_max_reached + l] = max(S[L.v_max_reached + l], v_peak)
    S[L.v + l], S[L.soc + l] = v_t, soc_t
    S[L.v_prev + l], S[L.t_env_prev + l] = math.nan, math.nan  # the secant carries on
    S[L.voc + l] = _lane_ocv(S, l, soc_t)
    S[L.step + l] = kl + steps
    S[L.code + l] = float(state_failure(v_t, soc_t, pc.soc_min))
    S[L.live + l] = 0.0 if S[L.code + l] != 0.0 or kl + steps >= n else 1.0
    S[L.did + l] = 1.0
    return True


@njit(cache=True, error_model="numpy")
def _set_segment(S, l, soc_pts, ocv_pts, ocv_k):
    """Point lane l at the OCV table segment holding its SoC (the clamped ends as flat ones)."""
    soc = S[L.soc + l]
    if soc < soc_pts[0]:
        S[L.seg_lo + l], S[L.seg_hi + l] = -math.inf, soc_pts[0]
        S[L.seg_slope + l], S[L.seg_pt + l], S[L.seg_ocv + l] = 0.0, 0.0, ocv_pts[0]
    elif soc >= soc_pts[-1]:
        S[L.seg_lo + l], S[L.seg_hi + l] = soc_pts[-1], math.inf
        S[L.seg_slope + l], S[L.seg_pt + l], S[L.seg_ocv + l] = 0.0, 0.0, ocv_pts[-1]
    else:
        j = ocv_segment(soc, soc_pts, int(S[L.seg_j + l]))
        S[L.seg_j + l] = j
        S[L.seg_lo + l], S[L.seg_hi + l] = soc_pts[j], soc_pts[j + 1]
        S[L.seg_slope + l], S[L.seg_pt + l], S[L.seg_ocv + l] = ocv_k[j], soc_pts[j], ocv_pts[j]


@njit(cache=True, error_model="numpy")
def _load(S, l, p, kind, grade, v0, dt, soc_pts, ocv_pts, ocv_k):
    """Fill lane l from the parameter row p."""
    gc, m, pc = gear_of(p), motor_of(p, kind), pack_of(p)
    S[L.k_g + l], S[L.kge + l], S[L.kg_per_eta + l] = gc.k_g, gc.kge, gc.kg_per_eta
    S[L.inv_kge + l], S[L.eta_per_kg + l] = gc.inv_kge, gc.eta_per_kg
    S[L.pmax + l], S[L.cmax + l], S[L.wmax + l], S[L.inv_band + l] = (
        m.pmax, m.cmax, m.wmax, m.inv_band)
    S[L.emf + l], S[L.r + l], S[L.x_per_wm + l], S[L.t_iph + l] = m.emf, m.r, m.x_per_wm, m.t_iph
    S[L.k + l], S[L.inv_2k + l] = m.k, m.inv_2k
    S[L.r_pack + l], S[L.inv_r_pack + l], S[L.inv_2r + l] = pc.r_pack, pc.inv_r_pack, pc.inv_2r
    S[L.i_dis_max + l], S[L.v_min + l], S[L.i_chg_max + l], S[L.v_max + l] = (
        pc.i_dis_max, pc.v_min, pc.i_chg_max, pc.v_max)
    S[L.inv_capacity_as + l] = pc.inv_capacity_as
    S[L.soc_min + l], S[L.soc_max + l], S[L.eta + l], S[L.inv_eta + l] = (
        pc.soc_min, pc.soc_max, pc.eta, pc.inv_eta)
    S[L.inv_energy_wh + l] = pc.inv_energy_wh
    m_eff = moving_mass_of(p)
    S[L.m_eff + l], S[L.inv_m_eff + l] = m_eff, 1.0 / m_eff
    S[L.f_static + l], S[L.roll_n + l], S[L.grade_n + l], S[L.aero_k + l] = loads_of(p, grade)
    eta_inv = p[P.inverter_efficiency]
    S[L.eta_inv + l], S[L.inv_eta_inv + l] = eta_inv, 1.0 / eta_inv
    S[L.mod_max + l], S[L.b_visc + l] = p[P.inverter_modulation_max], viscous_of(p, kind)
    S[L.aux + l], S[L.a_trac + l] = p[P.vehicle_aux_power_w], p[P.vehicle_traction_accel_max_mps2]
    kp, ki, kd = p[P.controller_kp_per_s], p[P.controller_ki_per_s2], p[P.controller_kd]
    for at, h in ((0, dt), (L.pid_sub_e_e - L.pid_e_e, dt / SUBSTEPS),
                  (L.pid_sw_e_e - L.pid_e_e, dt / SWITCH_SUBSTEPS)):
        tc = tracking_consts(kp, ki, kd, h)
        S[L.pid_e_e + at + l], S[L.pid_e_i + at + l], S[L.pid_e_u + at + l] = tc.e_e, tc.e_i, tc.e_u
        S[L.pid_i_e + at + l], S[L.pid_i_i + at + l], S[L.pid_i_u + at + l] = tc.i_e, tc.i_i, tc.i_u
    S[L.brake_max + l] = p[P.controller_brake_decel_max_mps2]
    S[L.inv_fade + l] = inv_fade_speed(p[P.controller_regen_min_speed_mps])
    S[L.ns + l] = p[P.battery_n_series]
    S[L.v + l], S[L.soc + l], S[L.v_max_reached + l], S[L.live + l] = (
        v0, p[P.battery_soc_init], v0, 1.0)
    S[L.v10_at + l], S[L.t100_at + l] = -1.0, -1.0
    S[L.v_prev + l], S[L.t_env_prev + l] = math.nan, math.nan  # no envelope secant yet
    _set_segment(S, l, soc_pts, ocv_pts, ocv_k)
    S[L.voc + l] = _lane_ocv(S, l, S[L.soc + l])


@njit(cache=True, error_model="numpy")
def _start(S, l, row, soc_pts, ocv_pts, ocv_k):
    """Put lane l (loaded) in the state of a START row; it sleeps until its step (`_wake`)."""
    for i in range(len(START_AT)):
        S[START_AT[i] + l] = row[i]
    S[L.live + l] = 0.0
    _set_segment(S, l, soc_pts, ocv_pts, ocv_k)
    S[L.voc + l] = _lane_ocv(S, l, S[L.soc + l])


@njit(cache=True, error_model="numpy")
def _wake(S, nl, start, k):
    """Wake the lanes whose START step is k; the next step at which one wakes (NEVER: none)."""
    nxt = NEVER
    for l in range(nl):
        at = int(start[l, H.step])
        if at == k:
            S[L.live + l] = 1.0
        elif at > k:
            nxt = min(nxt, at)
    return nxt


@njit(cache=True, error_model="numpy")
def _unload(S, l, p, kind, ref, dt, grade, v0, full_demand, o, tabs):
    """Lane l's results in the OUTPUTS layout."""
    v = S[L.v + l]
    err = ref[ref.shape[0] - 1] - v
    o[:] = 0.0
    flows_to_outputs(S, FLOWS_AT + l, W, o)
    o[O.max_abs_error_mps] = max(S[L.max_err + l], abs(err))
    o[O.sum_sq_error], o[O.n_error] = S[L.sse + l] + err * err, S[L.n_err + l] + 1.0
    o[O.soc_end], o[O.p_terminal_peak_w] = S[L.soc + l], S[L.p_peak + l]
    o[O.v_max_reached_mps] = S[L.v_max_reached + l]
    o[O.v10_mps], o[O.t_100kmh_s] = math.nan, math.nan
    if S[L.v10_at + l] >= 0.0:
        t0, v_a, v_b = S[L.v10_at + l], S[L.v10_v0 + l], S[L.v10_v1 + l]
        o[O.v10_mps] = speed_at_mps(V10_S, t0, S[L.v10_h + l], v_a, v_b)
    if S[L.t100_at + l] >= 0.0:
        t0, v_a, v_b = S[L.t100_at + l], S[L.t100_v0 + l], S[L.t100_v1 + l]
        o[O.t_100kmh_s] = time_at_s(KMH_100, t0, S[L.t100_h + l], v_a, v_b)
    m_eff = S[L.m_eff + l]
    o[O.ke_start_j], o[O.ke_end_j] = kinetic_energy_j(m_eff, v0), kinetic_energy_j(m_eff, v)
    if full_demand:
        o[O.v_terminal_mps] = terminal_speed_mps(p, kind, S[L.voc + l], grade, tabs)


@njit(cache=True, error_model="numpy")
def _record(S, nl, trace, row, ref_k):
    """Trace row of every lane that committed its step."""
    for l in range(nl):
        if S[L.did + l] > 0.0:
            trace[l, row, T.speed_ref_mps] = ref_k
            trace[l, row, T.speed_mps] = S[L.tr_v + l]
            trace[l, row, T.soc] = S[L.soc + l]
            trace[l, row, T.current_a] = S[L.tr_current + l]
            trace[l, row, T.power_w] = S[L.tr_p_term + l]
            trace[l, row, T.torque_nm] = S[L.tr_t_em + l]
            trace[l, row, T.motor_speed_rad_s] = S[L.tr_wm + l]


@njit(cache=True, error_model="numpy")
def _group(params, kind, ref, nxt, dt, grade, v0, full_demand, soc_pts, ocv_pts, ocv_k, out,
           trace, stride, steady_from, tabs, tabled, start):
    """Simulate the designs of params (at most W rows) over ref; fill out and trace; codes.

    With `start` rows (START layout, one per design), each design takes up from its row's state
    at its row's step; the group begins at the earliest.
    """
    nl = params.shape[0]
    S = np.zeros(len(LANE_VARS) * W)
    for l in range(nl):
        _load(S, l, params[l], kind, grade, v0, dt, soc_pts, ocv_pts, ocv_k)
    n = ref.shape[0] - 1
    want_trace = trace.shape[0] > 0
    if want_trace:
        steady_from = NEVER  # traces are recorded step by step
    ref_tail = ref[min(steady_from, n)]
    k, wake = 0, NEVER
    if start.shape[0] > 0:
        for l in range(nl):
            _start(S, l, start[l], soc_pts, ocv_pts, ocv_k)
        k = wake = int(start[:, H.step].min())
    while k < n:
        if k == wake:
            wake = _wake(S, nl, start, k)
        ref_k, ref_next = ref[k], ref[k + 1]
        n_live, n_inert, n_off = _advance_lanes(S, nl, kind, full_demand, k, ref_k, ref_next,
                                                ref_tail, dt, 1.0 / dt, steady_from, n, tabs,
                                                tabled)
        if n_off:
            for l in range(nl):
                if S[L.live + l] > 0.0 and S[L.sub + l] > 0.0:  # deferred: sub-stepped
                    _substeps(S, l, int(S[L.sub + l]), kind, full_demand, k, ref_k, ref_next,
                              ref_tail, dt, steady_from, n, tabs, soc_pts, ocv_pts, ocv_k)
                elif S[L.live + l] > 0.0 and S[L.did + l] == 0.0:  # deferred: settled or creeping
                    if S[L.jump + l] > 0.0 and not _creep(S, l, kind, n, dt, ref_tail, tabs):
                        S[L.creep + l] = -CREEP_BACKOFF
                    if S[L.did + l] == 0.0:
                        _advance_one(S, l, kind, full_demand, k, ref_k, ref_next, ref_tail, dt,
                                     1.0 / dt, steady_from, n, tabs, 1.0)
                if S[L.live + l] > 0.0 and not S[L.seg_lo + l] <= S[L.soc + l] < S[L.seg_hi + l]:
                    _set_segment(S, l, soc_pts, ocv_pts, ocv_k)
            n_live = 0
            for l in range(nl):
                n_live += S[L.live + l] > 0.0
        if want_trace and k % stride == 0:
            _record(S, nl, trace, k // stride, ref_k)
        if n_live == 0:  # every lane is done, or sleeps until `wake`
            if wake >= n:
                break
            k = wake
            continue
        k += 1
        if ref_k == 0.0 and n_inert == nl and not want_trace and nxt[k - 1] > k:
            k = _skip_idle(S, nl, k, min(nxt[k - 1], wake), dt, full_demand)
    codes = np.zeros(nl, dtype=np.int64)
    for l in range(nl):
        _unload(S, l, params[l], kind, ref, dt, grade, v0, full_demand, out[l], tabs)
        codes[l] = int(S[L.code + l])
    return codes


@njit(cache=True, error_model="numpy")
def _skip_idle(S, nl, k, k_next, dt, full_demand):
    """Jump every (inert) lane from step k to k_next, as the steps between would: return k_next."""
    skipped = k_next - k
    for l in range(nl):
        if S[L.live + l] > 0.0:
            S[L.n_err + l] += skipped
            S[L.calm + l] += skipped
            S[L.step + l] += skipped
            if not full_demand:  # V10 is recorded under full demand only (see OUTPUTS)
                continue
            for q in range(k, k_next):  # V10 of a car that has no torque at standstill
                if q * dt < V10_S <= q * dt + dt:
                    S[L.v10_at + l], S[L.v10_v0 + l], S[L.v10_v1 + l] = q * dt, 0.0, 0.0
                    S[L.v10_h + l] = dt
    return k_next


def next_busy(ref: np.ndarray) -> np.ndarray:
    """nxt[k]: the first step after k whose reference, or the next one, is non-zero (a step
    rises towards the next sample, so the one before a non-zero sample is not idle); len(ref)
    - 1 if none."""
    n = len(ref) - 1
    busy = np.flatnonzero((ref[1:n] != 0.0) | (ref[2:n + 1] != 0.0)) + 1
    pos = np.searchsorted(busy, np.arange(n), side="right")
    return np.where(pos < len(busy), busy[np.minimum(pos, len(busy) - 1)], n) \
        if len(busy) else np.full(n, n, dtype=np.int64)


@njit(cache=True, parallel=True, error_model="numpy")
def _simulate_groups(params, kind, ref, nxt, dt, grade, v0, full_demand, soc_pts, ocv_pts,
                     n_trace, stride, steady_from, tabs, tabled, bounds, start):
    n = params.shape[0]
    out = np.zeros((n, len(OUTPUTS)))
    codes = np.zeros(n, dtype=np.int64)
    traces = np.full((n if n_trace > 0 else 0, n_trace, len(TRACES)), np.nan)
    ocv_k = ocv_slopes(soc_pts, ocv_pts)
    for g in prange(bounds.shape[0] - 1):
        lo, hi = bounds[g], bounds[g + 1]
        tr = traces[lo:hi] if n_trace > 0 else traces
        st = start[lo:hi] if start.shape[0] > 0 else start
        codes[lo:hi] = _group(params[lo:hi], kind, ref, nxt, dt, grade, v0, full_demand,
                              soc_pts, ocv_pts, ocv_k, out[lo:hi], tr, stride, steady_from, tabs,
                              tabled, st)
    return out, codes, traces


#: The START steps of a group's designs lie within this many steps of its first: a design
#: sleeps until its step, but the group's vector loop computes its lane all along.
START_SPREAD = 100


def group_bounds(n: int, steps: np.ndarray | None = None) -> np.ndarray:
    """First row of each group, then n: W rows each, or for designs taken up at `steps`
    (sorted), at most W rows whose steps lie within START_SPREAD of the group's first."""
    if steps is None or n == 0:
        return np.append(np.arange(0, n, W), n).astype(np.int64)
    bounds = [0]
    for i in range(1, n):
        if i - bounds[-1] == W or steps[i] - steps[bounds[-1]] > START_SPREAD:
            bounds.append(i)
    return np.array([*bounds, n], dtype=np.int64)


def simulate_batch(params, kind, ref, dt, grade, v0, full_demand, soc_pts, ocv_pts, n_trace,
                   stride, tabs, tabled, steady_from=NEVER, start=None):
    """Simulate every row of `params` over `ref` (sampled every dt), W designs at a time.

    `tabs`, `tabled`: the batch tables and whether they are looked up (`Model.tables`,
    `Model.tabled`). `steady_from`: first step from which a settled state may be advanced in
    closed form (the fast path); the default keeps the reference forward simulation step by
    step. `start`: a START row per design, the state from which it is taken on at the row's
    step (the fast path's hand-over; the designs run sorted by step, `group_bounds`); None
    starts every design at step 0.

    Returns (outputs[N, len(OUTPUTS)], codes[N], traces[N or 0, n_trace, len(TRACES)]).
    """
    params = np.ascontiguousarray(params, dtype=np.float64)
    order = None if start is None else np.argsort(start[:, H.step], kind="stable")
    if order is None:
        start, bounds = np.empty((0, len(START))), group_bounds(len(params))
    else:
        params, start = params[order], np.ascontiguousarray(start[order], dtype=np.float64)
        bounds = group_bounds(len(params), start[:, H.step])
    out, codes, traces = _simulate_groups(params, kind, ref, next_busy(ref).astype(np.int64),
                                          dt, grade, v0, full_demand, soc_pts, ocv_pts, n_trace,
                                          stride, steady_from, tabs, bool(tabled), bounds, start)
    if order is None:
        return out, codes, traces
    back = np.argsort(order)
    return out[back], codes[back], traces[back] if len(traces) else traces
