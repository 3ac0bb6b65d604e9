"""`motor=pmsm_abc`: the paper's motor in the time domain, three phase currents under PWM-free
sinusoidal inverter voltages (eqs (5)-(12), Figs 5, 9 and 10).

Per phase k = 0, 1, 2 (angle theta_k = theta - 2 pi k / 3):
    v_k = V sin(theta_k),  V = a Vb / 2                      (inverter, eqs 5-6)
    E_k = Emf wm sin(theta_k)                                 (eq. 10, E = Emf wm as in pmsm_phasor)
    v_k = R i_k + L di_k/dt + M sum_{j != k} di_j/dt + E_k    (eq. 11)
    Pe = sum_k v_k i_k,  C = min(min(Pmax, Pe) / wm, Cmax)    (eq. 12, Fig. 10)
    theta' = p wm                                             (integrated electrical angle)
The paper writes sin(we * time): that is the angle only while we is constant; during any
acceleration it is wrong (its phase runs away by t dwe), so the angle is integrated instead.

Everything around the motor is the forward kernel's (`evpipe/sim/step.py`): the same vehicle,
battery, inverter, controller (PID at the outer dt, same anti-windup and braking split), the same
envelope (the pmsm_phasor limits) and the same energy accounts, OUTPUTS and TRACES. Inside each
outer step the motor runs on an electrical sub-step h; at every sub-step the controller's torque
demand is turned into the phase amplitude V that gives it in steady state (the inverse of the
phasor reading), then the currents evolve in time and the torque C they produce drives the car.
The currents are advanced by the trapezoidal rule in their modal form (the differential modes
see L - M, the zero-sequence mode L + 2 M), which is stable for any h; h is a fraction of the
electrical period at wmax and of the time constant (L - M) / R (`SUBSTEPS_PER_PERIOD`,
`SUBSTEPS_PER_TAU`). At standstill Pe / wm is 0 / 0: the paper takes Cmax (the car would creep
at idle), evpipe takes the limit wm -> 0+ of the same equations, which is the demanded torque.
The terminal speed Vmax is the steady state of these equations, i.e. the phasor force balance.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from evpipe.components.base import ConfigError
from evpipe.components.battery import current_for_power_a, soc_after
from evpipe.components.controller import (
    braking_saturated,
    drive_saturated,
    integrated,
    inv_fade_speed,
    loop_input,
    regen_fade,
    tracking_consts,
    tracking_step,
)
from evpipe.components.inverter import battery_power_w
from evpipe.components.motor import MOTOR_KINDS, drive_torque_max_nm, regen_torque_max_nm
from evpipe.components.transmission import shaft_torque_nm, wheel_force_n
from evpipe.components.vehicle import kinetic_energy_j, road_load_n, speed_after_mps
from evpipe.sim.layout import OUTPUTS, TRACES, O, P, T
from evpipe.sim.step import (
    FAIL_POWER,
    FLOWS,
    KMH_100,
    V10_S,
    add_flows,
    charge_power_max_w,
    drive_power_max_w,
    flows_to_outputs,
    gear_of,
    loads_of,
    motor_of,
    moving_mass_of,
    pack_of,
    speed_at_mps,
    split_torque_nm,
    state_failure,
    step_flows_w,
    terminal_speed_mps,
    time_at_s,
    traction_nm,
)

#: Sub-steps per electrical period at wmax and per (L - M) / R: the automatic sub-step is
#: h = min(2 pi / (p wmax) / SUBSTEPS_PER_PERIOD, tau / SUBSTEPS_PER_TAU), fitted to divide dt.
SUBSTEPS_PER_PERIOD = 40.0
SUBSTEPS_PER_TAU = 2.0
KIND_ABC = MOTOR_KINDS["pmsm_abc"]
KIND_PHASOR = MOTOR_KINDS["pmsm_phasor"]  # the envelope: the steady state of these equations
_W_EPS = 1e-9  # rad/s: below this the motor is at standstill (torque = demand, see above)
_SIN120 = math.sqrt(3.0) / 2.0
_TWO_PI = 2.0 * math.pi




@njit(cache=True)
def phase_amplitude_v(t_dem, wm, emf, r, z2, v_avail):
    """Phase amplitude V (in phase with E) giving torque t_dem in steady state [V].

    The inverse of the phasor reading: 1.5 V (V - E) R / |Z|^2 = t_dem wm, the larger root (the
    one nearer E, least current); the deepest regeneration, V = E / 2, when t_dem is beyond it.
    """
    e = emf * wm
    if r <= 0.0:
        return min(e, v_avail)
    disc = e * e + 4.0 * t_dem * wm * z2 / (1.5 * r)
    return min(0.5 * (e + math.sqrt(max(disc, 0.0))), v_avail)


@njit(cache=True)
def _trapezoid(inductance_h, r, h):
    """Coefficients (alpha, beta) of i' = alpha i + beta (u + u') for L di/dt = u - R i."""
    g = h * r / (2.0 * inductance_h)
    return (1.0 - g) / (1.0 + g), h / (2.0 * inductance_h) / (1.0 + g)


@njit(cache=True)
def _phase_sines(theta):
    """sin(theta - 2 pi k / 3) for k = 0, 1, 2."""
    s, c = math.sin(theta), math.cos(theta)
    return s, -0.5 * s - _SIN120 * c, -0.5 * s + _SIN120 * c


@njit(cache=True)
def _battery_limits_w(p, voc, soc):
    """Largest motor-side drive and charge powers the battery allows at OCV voc [W]."""
    pc, eta_inv, aux = pack_of(p), p[P.inverter_efficiency], p[P.vehicle_aux_power_w]
    return (drive_power_max_w(pc, eta_inv, voc, aux),
            charge_power_max_w(pc, 1.0 / eta_inv, voc, soc, aux))


@njit(cache=True)
def _drive_max(p, wm, v_avail, p_drive_w, t_grip, tabs):
    """Drive envelope of the phasor reading, and the grip limit t_grip."""
    return min(drive_torque_max_nm(motor_of(p, KIND_PHASOR), tabs, wm, v_avail, p_drive_w,
                                   False), t_grip)


@njit(cache=True)
def _regen_max(p, wm, v, p_charge_w, tabs):
    """Regeneration envelope of the phasor reading (incl. the deepest its equations allow)."""
    fade = regen_fade(v, inv_fade_speed(p[P.controller_regen_min_speed_mps]))
    return fade * regen_torque_max_nm(motor_of(p, KIND_PHASOR), tabs, wm, p_charge_w, False)


@njit(cache=True)
def _simulate_one(p, ref, dt, nsub, grade, v0, full_demand, soc_pts, ocv_pts, out, trace,
                  stride, tabs):
    """Advance one design over the reference trace; fill `out` (and `trace`); return a code."""
    gc, pack, m_eff = gear_of(p), pack_of(p), moving_mass_of(p)
    k_g, inv_m_eff = gc.k_g, 1.0 / m_eff
    aux, a_trac = p[P.vehicle_aux_power_w], p[P.vehicle_traction_accel_max_mps2]
    f_static, roll_n, grade_n, aero_k = loads_of(p, grade)
    r, emf, poles = p[P.motor_resistance_ohm], p[P.motor_emf_nm_per_a], p[P.motor_pole_pairs]
    b_visc, eta_inv = p[P.motor_viscous_nm_s_per_rad], p[P.inverter_efficiency]
    tc = tracking_consts(p[P.controller_kp_per_s], p[P.controller_ki_per_s2],
                         p[P.controller_kd], dt)
    brake_max, inv_dt = p[P.controller_brake_decel_max_mps2], 1.0 / dt
    l_self, l_mutual = p[P.motor_inductance_h], p[P.motor_mutual_inductance_h]
    l_diff = l_self - l_mutual
    h = dt / nsub
    inv_h = 1.0 / h
    a_d, b_d = _trapezoid(l_diff, r, h)
    a_0, b_0 = _trapezoid(l_self + 2.0 * l_mutual, r, h)
    v, soc, integ = v0, p[P.battery_soc_init], 0.0
    theta, ia, ib, ic = 0.0, 0.0, 0.0, 0.0
    s0, s1, s2 = _phase_sines(theta)
    out[:] = 0.0
    acc = np.zeros(len(FLOWS))
    out[O.ke_start_j] = kinetic_energy_j(m_eff, v0)
    out[O.v10_mps] = math.nan
    out[O.t_100kmh_s] = math.nan
    out[O.v_max_reached_mps] = v0
    n = ref.shape[0] - 1
    code = 0
    ns = p[P.battery_n_series]
    voc = ns * np.interp(soc, soc_pts, ocv_pts)  # the cell table, as battery.open_circuit_v
    for k in range(n):
        voc = ns * np.interp(soc, soc_pts, ocv_pts)
        p_drive, p_charge = _battery_limits_w(p, voc, soc)
        v_avail = p[P.inverter_modulation_max] * voc / 2.0
        wm0 = k_g * v
        err = ref[k] - v
        f_dem = 0.0
        saturated, integ_end, rise = True, integ, ref[k + 1] - ref[k]
        if not full_demand:  # the forward kernel's PID, anti-windup and braking demand
            f_res0 = road_load_n(v, f_static, aero_k)
            a_cmd, integ_end = tracking_step(tc, err, integ,
                                             loop_input(rise, inv_dt, f_res0, inv_m_eff, v),
                                             inv_dt, brake_max)
            f_dem = m_eff * a_cmd
            t_req = shaft_torque_nm(gc, f_dem) + b_visc * wm0
            grip0 = traction_nm(gc, m_eff, a_trac, f_res0, b_visc * wm0)
            saturated = (drive_saturated(t_req, _drive_max(p, wm0, v_avail, p_drive, grip0, tabs),
                                         err)
                         or braking_saturated(a_cmd, brake_max, err))
        sum_p, sum_i, sum_t = 0.0, 0.0, 0.0
        v_step0 = v
        for j in range(nsub):
            wm = k_g * v
            drag_nm = b_visc * wm
            f_res = road_load_n(v, f_static, aero_k)
            t_max = _drive_max(p, wm, v_avail, p_drive,
                               traction_nm(gc, m_eff, a_trac, f_res, drag_nm), tabs)
            if full_demand:
                t_dem = t_max
            else:
                t_dem = split_torque_nm(shaft_torque_nm(gc, f_dem) + drag_nm, t_max,
                                        _regen_max(p, wm, v, p_charge, tabs))
            x = poles * wm * l_diff
            vph = phase_amplitude_v(t_dem, wm, emf, r, r * r + x * x, v_avail)
            pe = vph * (s0 * ia + s1 * ib + s2 * ic)  # eq. (12), v . i
            t_em = t_dem
            if wm > _W_EPS:
                t_em = min(min(p[P.motor_power_max_w], pe) / wm, p[P.motor_torque_max_nm])
            f_motor = wheel_force_n(gc, t_em - drag_nm)
            f_fb = 0.0
            if not full_demand:
                f_fb = min(f_dem - wheel_force_n(gc, t_dem - drag_nm), 0.0)
            v_new = speed_after_mps(v, h, f_motor + f_fb - f_res, inv_m_eff)
            wm_mid = k_g * (0.5 * (v + v_new))
            # Electrical angle and currents over the sub-step (inverter voltage held, EMF moving).
            theta += poles * wm_mid * h
            if theta > _TWO_PI:
                theta -= _TWO_PI
            n0, n1, n2 = _phase_sines(theta)
            du0, du1 = vph - emf * wm, vph - emf * k_g * v_new
            ua0, ub0, uc0 = du0 * s0, du0 * s1, du0 * s2
            ua1, ub1, uc1 = du1 * n0, du1 * n1, du1 * n2
            i_m = (ia + ib + ic) / 3.0
            u_m = (ua0 + ub0 + uc0 + ua1 + ub1 + uc1) / 3.0
            i_m_new = a_0 * i_m + b_0 * u_m
            ia = a_d * (ia - i_m) + b_d * (ua0 + ua1 - u_m) + i_m_new
            ib = a_d * (ib - i_m) + b_d * (ub0 + ub1 - u_m) + i_m_new
            ic = a_d * (ic - i_m) + b_d * (uc0 + uc1 - u_m) + i_m_new
            s0, s1, s2 = n0, n1, n2
            # Battery and energy accounts, as in the forward kernel (pe is the motor's power).
            p_term = battery_power_w(pe, eta_inv, 1.0 / eta_inv) + aux
            current = current_for_power_a(pack, p_term, voc, pack.eta, pack.inv_eta)
            if not math.isfinite(current):
                code = FAIL_POWER
                break
            soc = soc_after(soc, current, h, pack.inv_capacity_as)
            flows = step_flows_w(voc, current, p_term, aux, pe, t_em, drag_nm, f_motor, wm_mid,
                                 v, v_new, inv_h, m_eff, roll_n, grade_n, f_res)
            add_flows(acc, 0, 1, flows, h)
            sum_p += p_term
            sum_i += current
            sum_t += t_em
            t0 = k * dt + j * h
            if t0 < V10_S <= t0 + h:
                out[O.v10_mps] = speed_at_mps(V10_S, t0, h, v, v_new)
            if math.isnan(out[O.t_100kmh_s]) and v < KMH_100 <= v_new:
                out[O.t_100kmh_s] = time_at_s(KMH_100, t0, h, v, v_new)
            v = v_new
            out[O.v_max_reached_mps] = max(out[O.v_max_reached_mps], v)
            code = state_failure(v, soc, pack.soc_min)
            if code:
                break
        integ = integrated(integ, integ_end, saturated, v == 0.0, err, rise, dt)
        # Step values: the peak is that of the step's mean power (a sub-step's would show the
        # phase currents' ripple).
        out[O.p_terminal_peak_w] = max(out[O.p_terminal_peak_w], sum_p / nsub)
        out[O.max_abs_error_mps] = max(out[O.max_abs_error_mps], abs(err))
        out[O.sum_sq_error] += err * err
        out[O.n_error] += 1.0
        if trace.shape[0] > 0 and k % stride == 0:
            row = k // stride
            trace[row, T.speed_ref_mps] = ref[k]
            trace[row, T.speed_mps] = v_step0
            trace[row, T.soc] = soc
            trace[row, T.current_a] = sum_i / nsub
            trace[row, T.power_w] = sum_p / nsub
            trace[row, T.torque_nm] = sum_t / nsub
            trace[row, T.motor_speed_rad_s] = wm0
        if code != 0:
            break
    flows_to_outputs(acc, 0, 1, out)
    err = ref[n] - v
    out[O.max_abs_error_mps] = max(out[O.max_abs_error_mps], abs(err))
    out[O.sum_sq_error] += err * err
    out[O.n_error] += 1.0
    out[O.soc_end] = soc
    out[O.ke_end_j] = kinetic_energy_j(m_eff, v)
    if full_demand:
        out[O.v_terminal_mps] = terminal_speed_mps(p, KIND_PHASOR, voc, grade, tabs)
    return code


@njit(cache=True, parallel=True)
def _batch(params, nsub, ref, dt, grade, v0, full_demand, soc_pts, ocv_pts, n_trace, stride,
           tabs):
    n = params.shape[0]
    out = np.zeros((n, len(OUTPUTS)))
    codes = np.zeros(n, dtype=np.int64)
    traces = np.full((n if n_trace > 0 else 0, n_trace, len(TRACES)), np.nan)
    empty = np.zeros((0, len(TRACES)))
    for i in prange(n):
        tr = traces[i] if n_trace > 0 else empty
        codes[i] = _simulate_one(params[i], ref, dt, nsub[i], grade, v0, full_demand, soc_pts,
                                 ocv_pts, out[i], tr, stride, tabs)
    return out, codes, traces


def substeps(params: np.ndarray, dt: float, per_period: float = SUBSTEPS_PER_PERIOD,
             per_tau: float = SUBSTEPS_PER_TAU) -> np.ndarray:
    """Electrical sub-steps per outer step for each design (rows in the kernel's PARAMS order)."""
    poles, wmax = params[:, P.motor_pole_pairs], params[:, P.motor_speed_max_rad_s]
    period_s = 2.0 * np.pi / (poles * wmax)
    l_diff = params[:, P.motor_inductance_h] - params[:, P.motor_mutual_inductance_h]
    r = params[:, P.motor_resistance_ohm]
    with np.errstate(divide="ignore"):
        tau_s = np.where(r > 0.0, l_diff / r, np.inf)
    h = np.minimum(period_s / per_period, tau_s / per_tau)
    return np.ceil(dt / h - 1e-9).astype(np.int64)


def check_params(params: np.ndarray) -> None:
    """pmsm_abc integrates L - M di/dt: the effective inductance must be positive."""
    l_self, l_mutual = params[:, P.motor_inductance_h], params[:, P.motor_mutual_inductance_h]
    bad = np.flatnonzero(l_self - l_mutual <= 0.0)
    if bad.size:
        raise ConfigError(
            f"motor.mutual_inductance_h={l_mutual[bad[0]]:g}: pmsm_abc needs it below "
            f"motor.inductance_h={l_self[bad[0]]:g} (L - M > 0 is the phase inductance)")


def simulate_batch(params, kind, ref, dt, grade, v0, full_demand, soc_pts, ocv_pts, n_trace,
                   stride, tabs, tabled, per_period: float = SUBSTEPS_PER_PERIOD,
                   per_tau: float = SUBSTEPS_PER_TAU):
    """`kernel.simulate_batch` for motor kind pmsm_abc: same arguments, same result arrays.

    `params` is in the forward kernel's PARAMS order; `kind` and `tabled` are accepted for the
    same signature (a three-phase motor on a cell pack looks nothing up).
    """
    del kind, tabled
    p = np.ascontiguousarray(params, dtype=float)
    check_params(p)
    nsub = substeps(p, dt, per_period, per_tau)
    return _batch(p, nsub, np.asarray(ref, float), float(dt), float(grade), float(v0),
                  bool(full_demand), soc_pts, ocv_pts, int(n_trace), int(stride), tabs)
