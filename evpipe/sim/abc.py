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

Everything around the motor is the forward kernel's: the same vehicle, battery, inverter,
controller (PID at the outer dt, same anti-windup and braking split), the same envelope (the
pmsm_phasor limits) and the same energy accounts, OUTPUTS and TRACES. Inside each outer step the
motor runs on an electrical sub-step h; at every sub-step the controller's torque demand is
turned into the phase amplitude V that gives it in steady state (the inverse of the phasor
reading), then the currents evolve in time and the torque C they produce drives the car.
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
from evpipe.components.battery import current_for_power_a
from evpipe.components.inverter import battery_power_w
from evpipe.components.motor import MOTOR_KINDS, drive_torque_max_nm, regen_torque_max_nm
from evpipe.components.transmission import shaft_torque_nm, wheel_force_n

# The forward kernel's column layout (parameters, outputs, traces, failure codes): one
# definition; numba's cache is keyed by the whole physics source (evpipe/_source.py).
from evpipe.sim.kernel import (
    B_VISC,
    BRAKE_MAX,
    CAP_AH,
    CMAX,
    CRR,
    EMF,
    ETA_G,
    ETA_INV,
    FAIL_POWER,
    J_ROT,
    KD,
    KI,
    KP,
    L_PH,
    M_KG,
    M_PH,
    MOD_MAX,
    NP,
    NS,
    O_DIST,
    O_EAERO,
    O_EBRAKE,
    O_ECHEM,
    O_ECU,
    O_EGEAR,
    O_EGRADE,
    O_EINT,
    O_EINV,
    O_EROLL,
    O_ETERM,
    O_EVISC,
    O_EWPOS,
    O_KE0,
    O_KE1,
    O_MAXERR,
    O_NERR,
    O_PPEAK,
    O_SOC,
    O_SSE,
    O_T100,
    O_V10,
    O_VMAXR,
    O_VTERM,
    OUTPUTS,
    PMAX,
    POLES,
    R_PH,
    RG,
    RW,
    SOC0,
    TRACES,
    V_REGEN,
    WMAX,
    G,
    charge_power_max_w,
    drive_power_max_w,
    motor_of,
    pack_of,
    road_load_of,
    state_failure,
    terminal_speed_mps,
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


_KMH_100 = 100.0 / 3.6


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
def _battery_limits_w(p, voc):
    """Largest motor-side drive and charge powers the battery allows at OCV voc [W]."""
    pc = pack_of(p)
    return (drive_power_max_w(pc, p[ETA_INV], voc),
            charge_power_max_w(pc, 1.0 / p[ETA_INV], voc))


@njit(cache=True)
def _drive_max(p, wm, v_avail, p_drive_w):
    return drive_torque_max_nm(motor_of(p, KIND_PHASOR), wm, v_avail, p_drive_w)


@njit(cache=True)
def _regen_max(p, wm, v, p_charge_w):
    """Regeneration envelope of the phasor reading (incl. the deepest its equations allow)."""
    fade = min(v / p[V_REGEN], 1.0) if p[V_REGEN] > 0.0 else 1.0
    return fade * regen_torque_max_nm(motor_of(p, KIND_PHASOR), wm, p_charge_w)


@njit(cache=True)
def _simulate_one(p, ref, dt, nsub, grade, v0, full_demand, soc_pts, ocv_pts, out, trace,
                  stride):
    """Advance one design over the reference trace; fill `out` (and `trace`); return a code."""
    k_g = p[RG] / p[RW]
    m_eff = p[M_KG] + p[J_ROT] * k_g * k_g
    cap_as = p[CAP_AH] * 3600.0 * p[NP]
    pack = pack_of(p)
    r_pack = pack.r_pack
    roll_n = p[M_KG] * p[G] * p[CRR] * math.cos(grade)
    grade_n = p[M_KG] * p[G] * math.sin(grade)
    r, emf, poles, b_visc = p[R_PH], p[EMF], p[POLES], p[B_VISC]
    l_diff = p[L_PH] - p[M_PH]
    h = dt / nsub
    a_d, b_d = _trapezoid(l_diff, r, h)
    a_0, b_0 = _trapezoid(p[L_PH] + 2.0 * p[M_PH], r, h)
    v, soc, integ, e_prev = v0, p[SOC0], 0.0, ref[0] - v0
    theta, ia, ib, ic = 0.0, 0.0, 0.0, 0.0
    s0, s1, s2 = _phase_sines(theta)
    out[:] = 0.0
    out[O_KE0] = 0.5 * m_eff * v0 * v0
    out[O_V10] = math.nan
    out[O_T100] = math.nan
    out[O_VMAXR] = v0
    n = ref.shape[0] - 1
    code = 0
    voc = p[NS] * np.interp(soc, soc_pts, ocv_pts)  # the cell table, as battery.open_circuit_v
    for k in range(n):
        voc = p[NS] * np.interp(soc, soc_pts, ocv_pts)
        p_drive, p_charge = _battery_limits_w(p, voc)
        v_avail = p[MOD_MAX] * voc / 2.0
        wm0 = k_g * v
        err = ref[k] - v
        f_dem = 0.0
        if not full_demand:  # the forward kernel's PID, anti-windup and braking demand
            a_cmd = max(p[KP] * err + p[KI] * integ + p[KD] * (err - e_prev) / dt, -p[BRAKE_MAX])
            f_dem = m_eff * a_cmd
            t_req = shaft_torque_nm(f_dem, k_g, p[ETA_G]) + b_visc * wm0
            saturated_hi = err > 0.0 and t_req > _drive_max(p, wm0, v_avail, p_drive)
            saturated_lo = a_cmd <= -p[BRAKE_MAX] and err < 0.0
            if not (saturated_hi or saturated_lo):
                integ += err * dt
        e_prev = err
        sum_p, sum_i, sum_t = 0.0, 0.0, 0.0
        v_step0 = v
        for j in range(nsub):
            wm = k_g * v
            drag_nm = b_visc * wm
            if full_demand:
                t_dem = _drive_max(p, wm, v_avail, p_drive)
            else:
                t_req = shaft_torque_nm(f_dem, k_g, p[ETA_G]) + drag_nm
                if t_req >= 0.0:
                    t_dem = min(t_req, _drive_max(p, wm, v_avail, p_drive))
                else:
                    t_dem = max(t_req, -_regen_max(p, wm, v, p_charge))
            x = poles * wm * l_diff
            vph = phase_amplitude_v(t_dem, wm, emf, r, r * r + x * x, v_avail)
            pe = vph * (s0 * ia + s1 * ib + s2 * ic)  # eq. (12), v . i
            t_em = t_dem
            if wm > _W_EPS:
                t_em = min(min(p[PMAX], pe) / wm, p[CMAX])
            f_motor = wheel_force_n(t_em - drag_nm, k_g, p[ETA_G])
            f_fb = 0.0
            if not full_demand:
                f_fb = min(f_dem - wheel_force_n(t_dem - drag_nm, k_g, p[ETA_G]), 0.0)
            f_res = road_load_of(p, v, grade)
            v_new = max(v + h * (f_motor + f_fb - f_res) / m_eff, 0.0)
            f_other = m_eff * (v_new - v) / h - f_motor  # = f_fb - f_res as actually applied
            v_mid = 0.5 * (v + v_new)
            wm_mid = k_g * v_mid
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
            # Battery and energy accounts, as in the forward kernel.
            p_term = battery_power_w(pe, p[ETA_INV])
            current = current_for_power_a(pack, p_term, voc)
            if not math.isfinite(current):
                code = FAIL_POWER
                break
            soc -= current * h / cap_as
            p_shaft = (t_em - drag_nm) * wm_mid
            p_wheel = f_motor * v_mid
            out[O_ECHEM] += voc * current * h
            out[O_EINT] += current * current * r_pack * h
            out[O_ETERM] += p_term * h
            out[O_EINV] += (p_term - pe) * h
            out[O_ECU] += (pe - t_em * wm_mid) * h
            out[O_EVISC] += drag_nm * wm_mid * h
            out[O_EGEAR] += (p_shaft - p_wheel) * h
            out[O_EWPOS] += max(p_wheel, 0.0) * h
            out[O_EROLL] += roll_n * v_mid * h
            out[O_EAERO] += (f_res - roll_n - grade_n) * v_mid * h
            out[O_EGRADE] += grade_n * v_mid * h
            out[O_EBRAKE] += -(f_other + f_res) * v_mid * h
            out[O_DIST] += v_mid * h
            sum_p += p_term
            sum_i += current
            sum_t += t_em
            t0 = k * dt + j * h
            if t0 < 10.0 <= t0 + h:
                out[O_V10] = v + (v_new - v) * (10.0 - t0) / h
            if math.isnan(out[O_T100]) and v < _KMH_100 <= v_new:
                out[O_T100] = t0 + h * (_KMH_100 - v) / (v_new - v)
            v = v_new
            out[O_VMAXR] = max(out[O_VMAXR], v)
            code = state_failure(v, soc)
            if code:
                break
        # Step values: the peak is taken on step means, like the forward kernel's per-step power.
        out[O_PPEAK] = max(out[O_PPEAK], sum_p / nsub)
        out[O_MAXERR] = max(out[O_MAXERR], abs(err))
        out[O_SSE] += err * err
        out[O_NERR] += 1.0
        if trace.shape[0] > 0 and k % stride == 0:
            row = k // stride
            trace[row, 0] = ref[k]
            trace[row, 1] = v_step0
            trace[row, 2] = soc
            trace[row, 3] = sum_i / nsub
            trace[row, 4] = sum_p / nsub
            trace[row, 5] = sum_t / nsub
            trace[row, 6] = wm0
        if code != 0:
            break
    err = ref[n] - v
    out[O_MAXERR] = max(out[O_MAXERR], abs(err))
    out[O_SSE] += err * err
    out[O_NERR] += 1.0
    out[O_SOC] = soc
    out[O_KE1] = 0.5 * m_eff * v * v
    if full_demand:
        out[O_VTERM] = terminal_speed_mps(p, KIND_PHASOR, voc, grade)
    return code


@njit(cache=True, parallel=True)
def _batch(params, nsub, ref, dt, grade, v0, full_demand, soc_pts, ocv_pts, n_trace, stride):
    n = params.shape[0]
    out = np.zeros((n, len(OUTPUTS)))
    codes = np.zeros(n, dtype=np.int64)
    traces = np.full((n if n_trace > 0 else 0, n_trace, len(TRACES)), np.nan)
    empty = np.zeros((0, len(TRACES)))
    for i in prange(n):
        tr = traces[i] if n_trace > 0 else empty
        codes[i] = _simulate_one(params[i], ref, dt, nsub[i], grade, v0, full_demand, soc_pts,
                                 ocv_pts, out[i], tr, stride)
    return out, codes, traces


def substeps(params: np.ndarray, dt: float, per_period: float = SUBSTEPS_PER_PERIOD,
             per_tau: float = SUBSTEPS_PER_TAU) -> np.ndarray:
    """Electrical sub-steps per outer step for each design (rows in the kernel's PARAMS order)."""
    period_s = 2.0 * np.pi / (params[:, POLES] * params[:, WMAX])
    l_diff = params[:, L_PH] - params[:, M_PH]
    with np.errstate(divide="ignore"):
        tau_s = np.where(params[:, R_PH] > 0.0, l_diff / params[:, R_PH], np.inf)
    h = np.minimum(period_s / per_period, tau_s / per_tau)
    return np.ceil(dt / h - 1e-9).astype(np.int64)


def check_params(params: np.ndarray) -> None:
    """pmsm_abc integrates L - M di/dt: the effective inductance must be positive."""
    l_diff = params[:, L_PH] - params[:, M_PH]
    bad = np.flatnonzero(l_diff <= 0.0)
    if bad.size:
        raise ConfigError(
            f"motor.mutual_inductance_h={params[bad[0], M_PH]:g}: pmsm_abc needs it below "
            f"motor.inductance_h={params[bad[0], L_PH]:g} (L - M > 0 is the phase inductance)")


def simulate_batch(params, kind, ref, dt, grade, v0, full_demand, soc_pts, ocv_pts, n_trace,
                   stride, per_period: float = SUBSTEPS_PER_PERIOD,
                   per_tau: float = SUBSTEPS_PER_TAU):
    """`kernel.simulate_batch` for motor kind pmsm_abc: same arguments, same result arrays.

    `params` is in the forward kernel's PARAMS order; `kind` is accepted for the same signature.
    """
    del kind
    p = np.ascontiguousarray(params, dtype=float)
    check_params(p)
    nsub = substeps(p, dt, per_period, per_tau)
    return _batch(p, nsub, np.asarray(ref, float), float(dt), float(grade), float(v0),
                  bool(full_demand), soc_pts, ocv_pts, int(n_trace), int(stride))
