"""Run FASTSim 3 (the optional `peers` extra) on evpipe's driving cycles.

FASTSim's step equations and the meaning of its outputs: docs/real_vehicles.md.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import yaml

from evpipe.scenarios import cycles
from evpipe.vehicles.fastsim_import import BATTERY_TABLES, BATTERY_TEMPERATURE_C, temperature_slice

INSTALL_HINT = "pip install 'evpipe[peers]' (FASTSim 3 from PyPI)"


def fastsim():
    """The `fastsim` module, or ImportError naming the extra that provides it."""
    try:
        import fastsim as fsim
    except ImportError as exc:
        raise ImportError(f"FASTSim is not installed ({exc}); {INSTALL_HINT}") from None
    return fsim


def version() -> str:
    return fastsim().__version__


def bev_resources() -> list[str]:
    """Names of the battery-electric vehicles among FASTSim's resources."""
    fsim = fastsim()
    names = [str(p) for p in fsim.Vehicle.list_resources()]
    return [n for n in names if fsim.Vehicle.from_resource(n).veh_type() == "BEV"]


def vehicle(source: str | Path):
    """A FASTSim vehicle from a resource name (e.g. 2022_Renault_Zoe_ZE50_R135.yaml) or a file."""
    fsim = fastsim()
    path = Path(source)
    if path.is_file():
        return fsim.Vehicle.from_file(str(path))
    name = str(source) if str(source).endswith(".yaml") else f"{source}.yaml"
    return fsim.Vehicle.from_resource(name)


def without_thermal(veh):
    """The vehicle as evpipe imports it: no cabin, HVAC or battery thermal model, and a
    temperature-dependent battery efficiency read at the importer's temperature."""
    data = yaml.safe_load(veh.to_yaml())  # the YAML form holds arrays as plain lists
    data["cabin"] = data["hvac"] = "None"
    res = data["pt_type"]["BEV"]["res"]
    res["thrml"] = "None"
    form = next(iter(res["eff_interp"])) if isinstance(res["eff_interp"], dict) else "Constant"
    if form in BATTERY_TABLES and BATTERY_TABLES[form] != form:
        res["eff_interp"] = temperature_slice(res["eff_interp"], BATTERY_TEMPERATURE_C)
    return fastsim().Vehicle.from_yaml(yaml.safe_dump(data), skip_init=False)


def cycle(name: str):
    """An evpipe cycle (nedc, wltc3b, udds, hwfet, us06) as a FASTSim Cycle, sample by sample."""
    trace = cycles.load(name)
    return fastsim().Cycle.from_dict({
        "name": name, "time_seconds": trace.time_s.tolist(),
        "speed_meters_per_second": trace.speed_mps.tolist()})


def sim_params():
    """FASTSim's defaults, except that a trace miss is recorded instead of raised."""
    fsim = fastsim()
    params = fsim.SimParams.default().to_dict()
    params["trace_miss_opts"] = "Allow"
    return fsim.SimParams.from_dict(params)


def simulate(veh, cyc, params=None):
    """One `SimDrive.run()` (a BEV starts at its max_soc); returns the finished SimDrive."""
    sim = fastsim().SimDrive(veh, cyc, params or sim_params())
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        sim.run()
    return sim


def energy(sim) -> dict:
    """Battery-terminal, chemical and wheel energy per km of a finished BEV run (needs history)."""
    veh = sim.to_dict()["veh"]
    res = veh["pt_type"]["BEV"]["res"]["state"]
    hist = veh["history"]
    dt_s = np.diff(np.asarray(hist["time_seconds"]))
    tractive_w = np.asarray(hist["pwr_tractive_watts"])[1:]
    km = veh["state"]["dist_meters"] / 1000.0
    per_km = 1.0 / (3600.0 * km)
    return {
        "distance_km": km,
        "trace_met": bool(veh["state"]["cyc_met_overall"]),
        "terminal_wh_per_km": res["energy_out_electrical_joules"] * per_km,
        "chemical_wh_per_km": res["energy_out_chemical_joules"] * per_km,
        "wheel_pos_wh_per_km": float(np.sum(np.maximum(tractive_w, 0.0) * dt_s)) * per_km,
        "wheel_net_wh_per_km": veh["state"]["energy_tractive_joules"] * per_km,
        "soc_end": res["soc"],
    }
