"""`evpipe-export design_id=<N> [name=<option>] [db=<url or path>] [conf=<config dir>]
[force=true]`: write stored design N, with every simulation parameter of its run's config, as the
config option `<conf>/design/<name>.yaml` (default name design_N, default conf the config tree
evpipe ships). `evpipe design=<name>` then reproduces its stored metrics.
"""

from __future__ import annotations

import sys

from evpipe.analysis.reuse import export_design
from evpipe.components.base import ConfigError
from evpipe.db import DEFAULT_URL, Store, StoreError

USAGE = ("evpipe-export design_id=<N> [name=<option>] [db=<url or path>] "
         "[conf=<config dir>] [force=true]")
ALLOWED = {"design_id": None, "name": None, "db": DEFAULT_URL, "conf": None, "force": "false"}


def parse(argv: list[str]) -> dict:
    """key=value arguments, with a one-line error (exit status 2) for anything else."""
    args = dict(ALLOWED)
    for arg in argv:
        key, sep, value = arg.partition("=")
        if not sep or key not in ALLOWED:
            _refuse(f"unknown argument {arg!r}; allowed: {', '.join(ALLOWED)}")
        args[key] = value
    if not (args["design_id"] or "").isdigit():
        _refuse(f"design_id={args['design_id']!r}: give a stored design_id")
    if args["force"] not in ("true", "false"):
        _refuse(f"force={args['force']!r}; allowed: true, false")
    return args


def _refuse(message: str) -> None:
    print(f"error: {message}\nusage: {USAGE}", file=sys.stderr)
    sys.exit(2)


def main(argv: list[str] | None = None) -> int:
    args = parse(sys.argv[1:] if argv is None else argv)
    try:
        with Store(args["db"], read_only=True) as store:
            path = export_design(store, int(args["design_id"]), args["name"], args["conf"],
                                 force=args["force"] == "true")
    except (StoreError, ConfigError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(path)
    print(f"use it: evpipe design={path.stem}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
