"""The public simulation API: `simulate(cfg, designs)` -> metrics (and traces) as DataFrames."""

from __future__ import annotations

import hashlib
import json
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np
import pandas as pd
from omegaconf import DictConfig, OmegaConf

from evpipe._source import compile_notice, physics_digest
from evpipe.components.base import ConfigError, check_value
from evpipe.scenarios import spec as scenario_spec
from evpipe.sim import fast
from evpipe.sim.layout import OUTPUTS, TRACES, P
from evpipe.sim.params import ALIASES, Model, build_model, canonical, param_matrix
from evpipe.sim.step import FAIL_DEPLETED, FAIL_NONFINITE, FAIL_POWER, FAIL_SOC_MIN
from evpipe.sim.strategies import STRATEGIES, strategy_for

FAIL_REASONS = {
    FAIL_NONFINITE: "simulation diverged (non-finite speed or state of charge)",
    FAIL_DEPLETED: "battery depleted (state of charge reached 0)",
    FAIL_POWER: "battery cannot deliver the demanded power (beyond its maximum power point)",
    FAIL_SOC_MIN: "battery depleted (state of charge reached battery.soc_min)",
}
_SIM_SECTIONS = ("vehicle", "cell", "battery", "inverter", "motor", "transmission", "controller",
                 "scenario", "performance", "sim")
_DT_META = {"low": 1e-4, "high": 1.0, "unit": "s", "integer": False}
_TRACE_META = {"low": 1e-4, "high": 60.0, "unit": "s", "integer": False}


class SimResult:
    """The per-design table, and the metrics, energy accounts and optional traces of every
    scenario; the long tables are built on first use (an optimiser's evaluator reads `table`).

    Every long table has the design's `row` (its position in the designs given) and `label`.
    """

    def __init__(self, designs: pd.DataFrame, values: dict[tuple[str, str], np.ndarray],
                 outputs: list[tuple[str, np.ndarray]], traces: pd.DataFrame | None):
        """`traces`: the long traces without labels (`row` positional), or None."""
        #: label, the design columns, battery_mass_kg, status, failure_reason
        self.designs = designs
        #: row, label, scenario, time_s, speed_kmh, ... (traces=...), else None
        self.traces = None if traces is None else self._keyed(traces)
        self._values = values  # (scenario, metric) -> one value per design (NaN: failed)
        self._outputs = outputs  # (scenario, kernel outputs in the OUTPUTS layout)

    @cached_property
    def metrics(self) -> pd.DataFrame:
        """Long metrics: row, label, scenario, metric, value (scenario by scenario)."""
        n, keys = len(self.designs), list(self._values)
        frame = pd.DataFrame({
            "row": np.tile(np.arange(n), len(keys)),
            "scenario": np.repeat(np.array([s for s, _ in keys], dtype=object), n),
            "metric": np.repeat(np.array([m for _, m in keys], dtype=object), n),
            "value": np.concatenate([self._values[k] for k in keys]) if keys else [],
        })
        return self._keyed(frame)

    @cached_property
    def energy(self) -> pd.DataFrame:
        """Per design and scenario: every energy account of the kernel [J]."""
        frames = []
        for name, out in self._outputs:
            frame = pd.DataFrame(out, columns=OUTPUTS)
            frame.insert(0, "scenario", name)
            frame.insert(0, "row", np.arange(len(out)))
            frames.append(frame)
        return self._keyed(pd.concat(frames, ignore_index=True))

    def table(self) -> pd.DataFrame:
        """The metrics as one `<scenario>.<metric>` column each, sorted by name, one row per
        design in order (what the evaluator stores)."""
        columns = self._columns()
        return pd.DataFrame({k: columns[k] for k in sorted(columns)}, index=self.designs.index)

    def wide(self) -> pd.DataFrame:
        """One row per design, indexed by label: the designs table, then one
        `<scenario>.<metric>` column per metric (the output contract's wide names)."""
        values = pd.DataFrame(self._columns(), index=self.designs.index)
        return self.designs.join(values).set_index("label")

    def _columns(self) -> dict[str, np.ndarray]:
        """Each metric's values by its `<scenario>.<metric>` name, scenario by scenario."""
        return {f"{s}.{m}": v for (s, m), v in self._values.items()}

    def _keyed(self, frame: pd.DataFrame) -> pd.DataFrame:
        """`label` inserted next to `row`."""
        labels = self.designs["label"].to_numpy(dtype=object)
        frame.insert(1, "label", labels[frame["row"].to_numpy()])
        return frame

    @staticmethod
    def labels_of(designs: pd.DataFrame, labels: Sequence[str] | None = None) -> list[str]:
        """The designs' labels: a `label` column, else `labels`, else `design_<row>`; unique."""
        if "label" not in designs.columns and labels is None:
            return [f"design_{i}" for i in range(len(designs))]
        found = [str(x) for x in (designs["label"] if "label" in designs.columns else labels)]
        if len(found) != len(designs):
            raise ConfigError(f"labels: {len(found)} given for {len(designs)} designs")
        repeated = sorted(x for x, n in Counter(found).items() if n > 1)
        if repeated:
            raise ConfigError(f"design labels must be unique; repeated: {', '.join(repeated)}")
        return found


def scenarios(cfg: DictConfig) -> list[scenario_spec.Scenario]:
    """The validated scenarios of a config: driving cycles then performance tests."""
    dt = check_value("sim.dt_s", cfg.sim.dt_s, _DT_META)
    found = []
    for group in ("scenario", "performance"):
        for name, entry in (OmegaConf.to_container(cfg[group], resolve=True) or {}).items():
            found.append(scenario_spec.build(name, entry, dt))
    names = [s.name for s in found]
    if len(set(names)) != len(names):
        raise ConfigError(f"scenario names must be unique across scenario and performance: {names}")
    if not found:
        raise ConfigError("scenario: nothing to run; select a scenario or a performance test")
    return found


def validate(cfg: DictConfig) -> tuple[Model, list[scenario_spec.Scenario]]:
    """Check every simulation parameter of a config before any simulation runs."""
    check_value("sim.trace_dt_s", cfg.sim.trace_dt_s, _TRACE_META)
    sim_path(cfg)
    return build_model(cfg), scenarios(cfg)


def sim_path(cfg: DictConfig) -> str:
    """The evaluation path `sim.path` (fast or forward; forward when the key is absent)."""
    path = cfg.sim.get("path", "forward")
    if path not in fast.PATHS:
        raise ConfigError(f"sim.path={path!r}: must be one of {', '.join(fast.PATHS)}")
    return path


def simulate(cfg: DictConfig, designs: pd.DataFrame, traces: bool | list[str] = False,
             labels: Sequence[str] | None = None) -> SimResult:
    """Simulate every design over every configured scenario.

    `designs` has one row per design and one column per varied parameter (aliases ns, np, emf,
    rg or dotted config paths), plus an optional `label` column; without it `labels` names the
    designs (default `design_<row>`). `traces`: True or a list of scenario names. One design and
    a batch containing it give identical numbers (on the fast path to within its documented
    tolerance of the forward one, docs "Performance"). `.wide()` gives one row per label.
    """
    return Simulation.of(cfg)(designs, traces, labels)


@dataclass(frozen=True)
class Simulation:
    """A config validated once, simulating batch after batch (`simulate` validates it on every
    call; an evaluator's backend keeps one of these)."""

    model: Model
    scenarios: list[scenario_spec.Scenario]
    path: str
    trace_dt_s: float

    @classmethod
    def of(cls, cfg: DictConfig) -> Simulation:
        """The validated simulation of a config (`validate`)."""
        model, scens = validate(cfg)
        return cls(model, scens, sim_path(cfg), float(cfg.sim.trace_dt_s))

    def __call__(self, designs: pd.DataFrame, traces: bool | list[str] = False,
                 labels: Sequence[str] | None = None) -> SimResult:
        """`simulate` of the designs."""
        model, scens, path = self.model, self.scenarios, self.path
        designs = designs.reset_index(drop=True)
        names = SimResult.labels_of(designs, labels)
        designs = designs.drop(columns="label", errors="ignore")
        params = param_matrix(model, designs)
        soc_pts, ocv_pts = model.ocv_table
        codes = np.zeros(len(designs), dtype=np.int64)
        reasons = np.full(len(designs), None, dtype=object)
        values, outputs, trace_frames = {}, [], []
        for scen in scens:
            want_trace = traces is True or (isinstance(traces, list | tuple)
                                            and scen.name in traces)
            stride = max(int(round(self.trace_dt_s / scen.dt_s)), 1)
            n_trace = (len(scen.speed_ref_mps) - 2) // stride + 1 if want_trace else 0
            name = strategy_for(model.motor_kind, path, want_trace)
            compile_notice(name)
            out, scen_codes, tr = STRATEGIES[name](params, model.motor_kind, scen, soc_pts, ocv_pts,
                                                   model.tables, model.tabled, n_trace, stride)
            for code in np.unique(scen_codes[scen_codes > 0]):
                hit = (scen_codes == code) & (codes == 0)
                reasons[hit] = f"{scen.name}: {FAIL_REASONS[int(code)]}"
                codes[hit] = code
            values.update(((scen.name, m), v) for m, v in _metrics(scen, out, params).items())
            outputs.append((scen.name, out))
            if want_trace:
                trace_frames.append(_traces(scen, tr, stride))
        table = designs.copy()
        table.insert(0, "label", names)
        table["battery_mass_kg"] = (params[:, P.battery_n_series] * params[:, P.battery_n_parallel]
                                    * params[:, P.cell_mass_kg])
        table["status"] = np.where(codes == 0, "ok", "failed")
        table["failure_reason"] = reasons
        for v in values.values():
            v[codes > 0] = np.nan
        return SimResult(table, values, outputs,
                         pd.concat(trace_frames, ignore_index=True) if trace_frames else None)


def _metrics(scen: scenario_spec.Scenario, out: np.ndarray,
             params: np.ndarray) -> dict[str, np.ndarray]:
    """Kernel outputs -> the output contract's metrics of one scenario, by name (km/h, kW at the
    edge)."""
    o = {name: out[:, i] for i, name in enumerate(OUTPUTS)}
    dist_km = o["distance_m"] / 1000.0
    with np.errstate(divide="ignore", invalid="ignore"):  # failed designs: no steps, no km
        per_km = np.where(dist_km > 0, 1.0 / dist_km, np.nan) / 3600.0
        rms_error = np.sqrt(o["sum_sq_error"] / o["n_error"])
    values = {
        "distance_km": dist_km,
        "max_speed_error_kmh": o["max_abs_error_mps"] * 3.6,
        "rms_speed_error_kmh": rms_error * 3.6,
        "soc_end": o["soc_end"],
        "soc_drop": params[:, P.battery_soc_init] - o["soc_end"],
        "energy_wh_per_km": o["e_terminal_j"] * per_km,
        "wheel_energy_pos_wh_per_km": o["e_wheel_pos_j"] * per_km,
        "peak_power_kw": o["p_terminal_peak_w"] / 1000.0,
        "max_speed_kmh": o["v_max_reached_mps"] * 3.6,
        "v10_kmh": o["v10_mps"] * 3.6,
        "vmax_kmh": o["v_terminal_mps"] * 3.6,
        "t_0_100_s": o["t_100kmh_s"],
    }
    return {m: np.array(values[m], dtype=float) for m in scen.metrics}


def _traces(scen: scenario_spec.Scenario, tr: np.ndarray, stride: int) -> pd.DataFrame:
    """Long trace table with units at the edge (km/h, kW)."""
    n, t = tr.shape[:2]
    ch = {name: tr[:, :, i].ravel() for i, name in enumerate(TRACES)}
    return pd.DataFrame({
        "row": np.repeat(np.arange(n), t),
        "scenario": scen.name,
        "time_s": np.tile(np.arange(t) * stride * scen.dt_s, n),
        "speed_ref_kmh": ch["speed_ref_mps"] * 3.6,
        "speed_kmh": ch["speed_mps"] * 3.6,
        "soc": ch["soc"],
        "current_a": ch["current_a"],
        "power_kw": ch["power_w"] / 1000.0,
        "torque_nm": ch["torque_nm"],
        "motor_speed_rad_s": ch["motor_speed_rad_s"],
    }).dropna(subset=["speed_kmh"]).reset_index(drop=True)


def model_hash(cfg: DictConfig, variables: list[str] | tuple[str, ...] = tuple(ALIASES)) -> str:
    """Hash of everything that affects a simulation except the given design variables."""
    sections = {s: OmegaConf.to_container(cfg[s], resolve=True) for s in _SIM_SECTIONS}
    sections["sim"] = {k: v for k, v in sections["sim"].items() if k != "trace_dt_s"}
    for name in variables:
        section, key = canonical(name).split(".")
        sections[section].pop(key, None)
    payload = json.dumps({"config": sections, "source": physics_digest()}, sort_keys=True,
                         default=str)
    return hashlib.sha256(payload.encode()).hexdigest()[:16]
