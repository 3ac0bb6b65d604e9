"""Write an imported vehicle as evpipe config files, each naming its source, licence and gaps."""

from __future__ import annotations

import re
from pathlib import Path

import yaml

from evpipe.config import CONF_DIR
from evpipe.errors import ConfigError
from evpipe.vehicles.fastsim_import import LICENCE, Imported

#: The whole car is one selection: `vehicle=<name>` overrides these groups with `<name>`.
CAR_GROUPS = ("motor", "battery", "transmission")
#: The inverter of every imported car: FASTSim's motor efficiency already includes it.
INVERTER = "lumped"
INVERTER_YAML = """\
# The inverter of a motor whose efficiency map already includes the power electronics (FASTSim's
# ElectricMachine lumps them): no further loss.
defaults:
  - default
  - _self_
efficiency: 1.0
"""


def header(imported: Imported) -> list[str]:
    """Comment lines: source, versions, licence, then every unsupported or approximated field."""
    lines = [f"Imported from FASTSim 3 by `python -m evpipe.vehicles import`: {imported.title}.",
             f"Source: {imported.source}.", LICENCE,
             "Changes: translated to evpipe's schema (docs/real_vehicles.md); re-import rather "
             "than edit."]
    sections = (("Unsupported (in the source, not simulated by evpipe)", imported.unsupported),
                ("Approximated", imported.approximated), ("Notes", imported.notes))
    for title, items in sections:
        if items:
            lines += [f"{title}:", *(f"  - {item}" for item in items)]
    return [f"# {line}".rstrip() for line in lines]


def _value(value) -> str:
    return yaml.safe_dump(value, default_flow_style=True, width=10**6).strip().removesuffix(
        "\n...").removesuffix(" ...")


def body(values: dict, origins: dict) -> list[str]:
    """`key: value  # FASTSim field` lines (lists in flow style, full float precision)."""
    return [f"{key}: {_value(value)}  # {origins[key]}" for key, value in values.items()]


def files(imported: Imported) -> dict[str, str]:
    """Relative path under a conf directory -> text, for every file of the imported car."""
    head = header(imported)
    name = imported.name
    overrides = [f"  - override /{g}@_global_.{g}: {name}" for g in CAR_GROUPS]
    overrides.append(f"  - override /inverter@_global_.inverter: {INVERTER}")
    groups = {
        "vehicle": ["defaults:", *overrides, "  - _self_"],
        "transmission": ["defaults:", "  - default  # gear_ratio: not in FASTSim (see the docs)",
                         "  - _self_"],
        "motor": [], "battery": [],
    }
    out = {f"inverter/{INVERTER}.yaml": INVERTER_YAML}
    for group, preamble in groups.items():
        lines = [*head, *preamble,
                 *body(imported.configs[group], imported.origins[group])]
        out[f"{group}/{name}.yaml"] = "\n".join(lines) + "\n"
    return out


def write(imported: Imported, conf_dir: Path, force: bool = False) -> list[Path]:
    """Write the car's files under conf_dir; refuse to overwrite another car's files."""
    texts = files(imported)
    paths = {conf_dir / rel: text for rel, text in texts.items()}
    clash = [p for p in paths if p.exists() and p.name != f"{INVERTER}.yaml" and not force]
    if clash:
        raise ConfigError(f"{clash[0]}: exists; choose another --name or pass --force")
    for path, text in paths.items():
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    return list(paths)


def imported_source(name: str, conf_dir: Path = CONF_DIR) -> str:
    """The FASTSim resource an imported car came from, read from its vehicle file's header."""
    path = conf_dir / "vehicle" / f"{name}.yaml"
    text = path.read_text() if path.is_file() else ""
    match = re.search(r"^# Source: FASTSim \S+ resource (.+?\.yaml)", text, re.MULTILINE)
    if match is None:
        raise ConfigError(f"vehicle={name}: not a car imported from a FASTSim resource "
                          f"(no such header in {path})")
    return match.group(1)
