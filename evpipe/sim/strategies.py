"""Integration strategies over the one step physics (`evpipe.sim.step`).

Each strategy simulates a batch of parameter rows over one scenario (with the OCV table and the
batch tables of `Model`) and returns the same arrays with the same failure codes:
(outputs[N, len(OUTPUTS)], codes[N], traces or None).
`forward` is the fixed-step reference; `fast` (the default `sim.path`) takes the quasi-static
pass where a batch can follow a cycle and the forward steps elsewhere; `pmsm_abc` integrates the
three-phase motor's electrical angle with sub-steps. The config chooses one (`strategy_for`).
"""

from __future__ import annotations

from evpipe.registry import Registry
from evpipe.sim import abc, fast
from evpipe.sim import kernel as K

STRATEGIES = Registry("strategy")


@STRATEGIES.register("forward")
def forward(params, kind, scen, soc_pts, ocv_pts, tabs, tabled, n_trace, stride):
    return K.simulate_batch(params, kind, scen.speed_ref_mps, scen.dt_s, scen.grade_rad,
                            scen.speed_init_mps, scen.full_demand, soc_pts, ocv_pts, n_trace,
                            stride, tabs, tabled)


@STRATEGIES.register("fast")
def fast_path(params, kind, scen, soc_pts, ocv_pts, tabs, tabled, n_trace, stride):
    out, codes = fast.simulate_scenario(params, kind, scen, soc_pts, ocv_pts, tabs, tabled)
    return out, codes, None


@STRATEGIES.register("pmsm_abc")
def pmsm_abc(params, kind, scen, soc_pts, ocv_pts, tabs, tabled, n_trace, stride):
    return abc.simulate_batch(params, kind, scen.speed_ref_mps, scen.dt_s, scen.grade_rad,
                              scen.speed_init_mps, scen.full_demand, soc_pts, ocv_pts, n_trace,
                              stride, tabs, tabled)


def strategy_for(motor_kind: int, path: str, traces: bool) -> str:
    """The strategy of a motor reading and `sim.path`; traces are recorded by forward steps."""
    if motor_kind == abc.KIND_ABC:
        return "pmsm_abc"
    return "fast" if path == "fast" and not traces else "forward"
