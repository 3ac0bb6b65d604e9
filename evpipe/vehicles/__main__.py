"""`python -m evpipe.vehicles import <FASTSim 3 vehicle YAML | resource name>` and `... list`.

`import` writes conf/vehicle/, motor/, battery/, transmission/ files for one car (selected as a
whole by `vehicle=<name>`), prints every unsupported or approximated field, then validates the
car as `python -m evpipe vehicle=<name>` would compose it. Resource names need FASTSim (the
`peers` extra); files do not.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import yaml

import evpipe
from evpipe.config import CONF_DIR, load_config
from evpipe.errors import ConfigError, EvpipeError
from evpipe.vehicles import fastsim_run
from evpipe.vehicles.fastsim_import import REGEN_RULES, Imported, translate
from evpipe.vehicles.write import write


def load_source(source: str) -> tuple[dict, str]:
    """The FASTSim vehicle as a mapping, and how to name its source."""
    path = Path(source)
    if path.is_file():
        try:
            data = yaml.safe_load(path.read_text())
        except (yaml.YAMLError, UnicodeDecodeError) as exc:
            raise ConfigError(f"vehicle file {path}: not readable YAML ({type(exc).__name__})") \
                from None
        if not isinstance(data, dict):
            raise ConfigError(f"vehicle file {path}: not a FASTSim vehicle (no mapping at the top)")
        return data, f"file {path.name}"
    try:
        fsim = fastsim_run.fastsim()
    except ImportError:
        raise ConfigError(f"vehicle {source!r}: no such file; FASTSim resource names need "
                          f"FASTSim: {fastsim_run.INSTALL_HINT}") from None
    names = [str(p) for p in fsim.Vehicle.list_resources()]
    name = next((n for n in names if source in (n, n.removesuffix(".yaml"))), None)
    if name is None:
        raise ConfigError(f"vehicle {source!r}: no such file or FASTSim resource; battery-electric "
                          f"resources: {', '.join(fastsim_run.bev_resources())}")
    data = yaml.safe_load(fsim.Vehicle.from_resource(name).to_yaml())
    return data, f"FASTSim {fsim.__version__} resource {name}"


def validate(name: str, conf_dir: Path) -> None:
    """Compose `vehicle=<name>` (conf_dir searched after the package's configs) and validate."""
    overrides = [f"vehicle={name}"]
    if conf_dir.resolve() != CONF_DIR:
        overrides.append(f"hydra.searchpath=[file://{conf_dir.resolve()}]")
    evpipe.validate(load_config(overrides))


def report(imported: Imported, written: list[Path]) -> None:
    print(f"imported {imported.title} as vehicle={imported.name}:")
    for path in written:
        print(f"  wrote {path}")
    for title, items in (("unsupported (not simulated)", imported.unsupported),
                         ("approximated", imported.approximated)):
        print(f"{title}: {len(items) or 'none'}")
        for item in items:
            print(f"  - {item}")


def cmd_import(args: argparse.Namespace) -> int:
    data, source = load_source(args.source)
    imported = translate(data, source, args.name, args.regen)
    report(imported, write(imported, args.conf_dir, args.force))
    try:
        validate(imported.name, args.conf_dir)
    except EvpipeError as exc:
        print(f"written, but evpipe does not validate vehicle={imported.name}: {exc}")
        return 1
    print(f"validated: python -m evpipe vehicle={imported.name}")
    return 0


def cmd_list(args: argparse.Namespace) -> int:
    shipped = sorted(p.stem for p in (args.conf_dir / "vehicle").glob("*.yaml")
                     if "Imported from FASTSim" in p.read_text())
    print(f"imported vehicles in {args.conf_dir}: {', '.join(shipped) or 'none'}")
    try:
        print(f"FASTSim {fastsim_run.version()} BEV resources: "
              f"{', '.join(fastsim_run.bev_resources())}")
    except ImportError as exc:
        print(f"FASTSim resources: not available ({exc})")
    return 0


def parser() -> argparse.ArgumentParser:
    top = argparse.ArgumentParser(prog="python -m evpipe.vehicles", description=__doc__)
    sub = top.add_subparsers(dest="command", required=True)
    imp = sub.add_parser("import", help="translate a FASTSim 3 BEV into evpipe configs")
    imp.add_argument("source", help="a FASTSim 3 vehicle YAML file, or a FASTSim resource name")
    imp.add_argument("--name", help="config name (default: from the vehicle's name)")
    imp.add_argument("--regen", choices=REGEN_RULES, default="fastsim",
                     help="regeneration efficiency: FASTSim 3.1.0's rule (efficiency at zero "
                          "power) or the map mirrored")
    imp.add_argument("--force", action="store_true", help="overwrite an existing car")
    for command in (imp, sub.add_parser("list", help="imported cars and FASTSim's BEVs")):
        command.add_argument("--conf-dir", type=Path, default=CONF_DIR,
                             help="config root to write into (default: evpipe's own)")
    return top


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    try:
        return {"import": cmd_import, "list": cmd_list}[args.command](args)
    except EvpipeError as exc:
        print(f"evpipe: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
