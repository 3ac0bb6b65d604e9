"""Generated bad values at every declared key: one line naming the key, nothing stored.

Every key with a declared range or kind (the components' `param` fields, the settings of
evpipe/settings.py, the design points, the problem's bounds) gets values hypothesis generates
outside what it allows: below or above the range, fractional where whole numbers are due, NaN and
infinities, text, booleans, lists. `evpipe.app.run` must refuse each with one `EvpipeError` line
that names the key and says what is allowed, before it opens the database: the database file's
bytes stay the same. A few cases also run end to end (`python -m evpipe`): exit status 2, one
line on stderr, no traceback.
"""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import math
import os
import sqlite3
import subprocess
import sys
from pathlib import Path

import pytest
from db_synth import two_studies_db
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from omegaconf import OmegaConf, open_dict

from evpipe import app
from evpipe import settings as declared
from evpipe.backends import BACKENDS
from evpipe.components import COMPONENTS
from evpipe.components.base import numeric_fields
from evpipe.contract import ALIASES, MODES
from evpipe.errors import EvpipeError
from evpipe.optimize.algorithms import ALGORITHMS
from tests.conftest import ROOT, compose_cfg

EXAMPLES = settings(
    max_examples=10,
    deadline=None,
    database=None,  # no .hypothesis folder in the checkout
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
WRONG_TYPES = st.one_of(
    st.text(min_size=1, max_size=8).filter(lambda s: not _looks_numeric(s)),
    st.booleans(),
    st.lists(st.integers(), max_size=2),
)


def _looks_numeric(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def bad_numbers(meta) -> st.SearchStrategy:
    """Values outside a declared numeric range (or not whole where an integer is due)."""
    low, high = meta["low"], meta["high"]
    out = [
        st.sampled_from([math.nan, math.inf, -math.inf]),
        st.floats(max_value=low, exclude_max=True, allow_nan=False, allow_infinity=False),
        st.floats(min_value=high, exclude_min=True, allow_nan=False, allow_infinity=False),
        WRONG_TYPES,
    ]
    if meta["integer"]:
        out.append(st.floats(min_value=low, max_value=high).filter(lambda x: not x.is_integer()))
        out.append(st.integers(max_value=math.ceil(low) - 1))
    return st.one_of(out)


def bad_declared(meta) -> st.SearchStrategy:
    """Values a non-numeric declaration (flag, choice, text, levels) refuses."""
    kind = meta["kind"]
    if kind == "flag":
        return st.one_of(st.integers(), st.text(max_size=5), st.none())
    if kind == "choice":
        return st.one_of(st.text(max_size=8).filter(lambda s: s not in meta["allowed"]),
                         st.integers())
    if kind == "levels":
        return bad_numbers(declared.LEVELS)
    values = st.one_of(st.sampled_from(["", "  "]), st.integers(), st.booleans())
    return values if meta["optional"] else st.one_of(values, st.none())


# the declared keys -------------------------------------------------------------------------------
def _component_keys() -> list[tuple[str, str, object]]:
    """(override key, key in the message, strategy) of every component parameter."""
    return [
        (f"{section}.{f.name}", f"{section}.{f.name}", bad_numbers(f.metadata))
        for section, cls in COMPONENTS.items()
        for f in numeric_fields(cls)
    ]


def _settings_keys(prefix: str, cls, shown: str | None = None) -> list[tuple[str, str, object]]:
    """Every declared field of a settings class (nested sections included)."""
    keys = []
    for f in dataclasses.fields(cls):
        key = f"{prefix}{f.name}"
        named = f"{shown if shown is not None else prefix}{f.name}"
        if f.metadata.get("kind") == "section":
            keys += _settings_keys(f"{key}.", f.metadata["cls"], f"{named}.")
        elif "low" in f.metadata:
            keys.append((key, named, bad_numbers(f.metadata)))
        elif "kind" in f.metadata:
            keys.append((key, named, bad_declared(f.metadata)))
    return keys


def _point_keys() -> list[tuple[str, str, object]]:
    return [
        (f"design.points.0.{name}", f"design.points[0].{name}",
         bad_numbers(declared.parameter_meta(name)[1]))
        for name in ALIASES
    ]


def _problem_keys() -> list[tuple[str, str, object]]:
    cfg = compose_cfg()
    keys = []
    for i, v in enumerate(cfg.problem.variables):
        meta = declared.parameter_meta(v.name)[1]
        for bound in ("low", "high"):
            keys.append((f"problem.variables.{i}.{bound}", f"problem.variables[{i}].{bound}",
                         bad_numbers(meta)))
    non_finite = st.one_of(st.sampled_from([math.nan, math.inf, -math.inf]), WRONG_TYPES)
    for i, c in enumerate(cfg.problem.constraints):
        for bound in ("min", "max"):
            if c.get(bound) is not None:
                keys.append((f"problem.constraints.{i}.{bound}",
                             f"problem.constraints[{i}].{bound}", non_finite))
    return keys


# the config each kind of key is checked in: optimizer and evaluator kinds each their own
CONTEXTS = {
    "simulate": [],
    **{f"optimizer={k}": ["mode=optimize", f"optimizer={k}"] for k in declared.OPTIMIZERS},
    "evaluator=dask": ["evaluator=dask"],
    "calibrate": ["+experiment=paper_calibration"],
}
KEYS = [
    *[("simulate", *k) for k in _component_keys()],
    *[("simulate", *k) for k in _settings_keys("", declared.Run)],
    *[("simulate", *k) for k in _settings_keys("db.", declared.Db)],
    *[("simulate", *k) for k in _settings_keys("evaluator.", declared.SerialEvaluator)],
    *[("evaluator=dask", *k) for k in _settings_keys("evaluator.", declared.DaskEvaluator)],
    *[(f"optimizer={kind}", *k) for kind, cls in declared.OPTIMIZERS.items()
      for k in _settings_keys("optimizer.", cls)],
    *[("calibrate", *k) for k in _settings_keys("calibration.", declared.Calibration)],
    *[("simulate", *k) for k in _point_keys()],
    *[("optimizer=nsga2", *k) for k in _problem_keys()],
]
# keys whose value selects the config section itself (checked by the tests of their registry)
SELECTORS = {"mode", "evaluator.kind", "optimizer.kind"}


@pytest.fixture(scope="module")
def db(tmp_path_factory) -> Path:
    return two_studies_db(tmp_path_factory.mktemp("values") / "ev.duckdb")


@pytest.fixture(scope="module")
def base_cfgs(db) -> dict:
    """One composed config per context, on the test database (a calibration writes its
    options into the database's folder, never into the package); composed once (slow)."""
    where = [f"db.url=duckdb:///{db}", f"calibration.conf_dir={db.parent}"]
    return {name: compose_cfg(*where, *overrides) for name, overrides in CONTEXTS.items()}


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_every_kind_the_settings_declare_is_a_registered_kind():
    assert set(declared.OPTIMIZERS) == set(ALGORITHMS)
    assert set(declared.EVALUATORS) == set(BACKENDS)
    assert dataclasses.fields(declared.Run)[1].metadata["allowed"] == MODES


def test_the_keys_cover_every_section():
    sections = {key.split(".")[0] for _, key, _, _ in KEYS}
    assert set(COMPONENTS) | {"db", "evaluator", "optimizer", "design", "problem", "seed",
                              "name", "report", "resume"} <= sections
    assert len(KEYS) > 100


@pytest.mark.parametrize(
    ("context", "key", "named", "values"),
    [k for k in KEYS if k[1] not in SELECTORS],
    ids=[f"{k[0]}:{k[1]}" for k in KEYS if k[1] not in SELECTORS],
)
@EXAMPLES
@given(data=st.data())
def test_a_bad_value_is_refused_in_one_line_before_the_database_is_touched(
    base_cfgs, db, context, key, named, values, data
):
    value = data.draw(values)
    cfg = copy.deepcopy(base_cfgs[context])
    with open_dict(cfg):
        OmegaConf.update(cfg, key, value, merge=False, force_add=True)
    before = _digest(db)
    with pytest.raises(EvpipeError) as err:
        app.run(cfg)
    message = str(err.value)
    assert "\n" not in message
    assert message.startswith(f"{named}=") or f" {named}=" in message or f"{named}:" in message
    assert _digest(db) == before


# end to end ------------------------------------------------------------------------------------
def _sqlite_file(path: Path) -> str:
    with sqlite3.connect(path) as con:
        con.execute("CREATE TABLE t (a)")
    return str(path)


END_TO_END = {
    "n_series-inf": (["battery.n_series=inf"], "battery.n_series=inf: must be an integer"),
    "crossover-eta": (["mode=optimize", "optimizer.crossover.eta=-1"],
                      "optimizer.crossover.eta=-1: must be a number in [0, 1000]"),
    "url-empty": (["db.url="], "db.url='': must be a DuckDB file path, duckdb:///<file> or"),
    "url-bogus": (["db.url=bogus://x/y"], "unknown kind 'bogus'"),
    "url-proc": (["db.url=duckdb:////proc/evpipe.duckdb"], "cannot create /proc/evpipe.duckdb"),
    "url-sqlite": (["db.url={sqlite}"], "is a SQLite database"),
}


@pytest.mark.slow
def test_bad_input_end_to_end_exits_2_with_one_line(tmp_path, db):
    """Every case as its own `python -m evpipe` process (run side by side), database unchanged."""
    before = _digest(db)
    sqlite = _sqlite_file(tmp_path / "lite.db")
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    procs = {}
    for name, (overrides, _) in END_TO_END.items():
        args = [o.replace("{sqlite}", sqlite) for o in overrides]
        if not any(a.startswith("db.url=") for a in args):
            args.append(f"db.url=duckdb:///{db}")
        procs[name] = subprocess.Popen(
            [sys.executable, "-m", "evpipe", *args, f"hydra.run.dir={tmp_path / name}"],
            cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        )
    for name, proc in procs.items():
        out, err = proc.communicate(timeout=300)
        says = END_TO_END[name][1]
        assert proc.returncode == 2, (name, err)
        assert err.count("\n") == 1 and "Traceback" not in err, (name, err)
        assert err.startswith("evpipe: error: ") and says in err, (name, err)
    assert _digest(db) == before
    assert not (tmp_path / "runs").exists()


def test_the_docs_table_names_every_declared_setting_with_its_range():
    """docs/configuration.md lists each key of evpipe/settings.py with the range it declares."""
    from evpipe.components.base import _bound
    from tests.conftest import docs_page

    rows = {line.split("|")[1].strip(" `"): line for line in docs_page("configuration")
            .splitlines() if line.startswith("| `")}
    for cls, prefix in [(declared.Run, ""), (declared.Db, "db."), (declared.Calibration,
                        "calibration."), *[(c, "evaluator.") for c in declared.EVALUATORS.values()],
                        *[(c, "optimizer.") for c in declared.OPTIMIZERS.values()]]:
        for key, _, _ in _settings_keys(prefix, cls):
            if key.endswith(".kind"):
                continue
            assert key in rows, key
            meta = _meta(cls, key[len(prefix):])
            if "low" in meta:
                assert f"[{_bound(meta['low'])}, {_bound(meta['high'])}]" in rows[key], key


def _meta(cls, dotted: str):
    head, _, rest = dotted.partition(".")
    field = {f.name: f for f in dataclasses.fields(cls)}[head]
    return _meta(field.metadata["cls"], rest) if rest else field.metadata
