"""The built wheel runs on its own: config tree, cycle data and console scripts ship inside it.

The wheel is installed without dependencies into a temporary folder on this interpreter
(`pip install --no-deps --target`), and run from outside the checkout with only that folder on
PYTHONPATH. Its numba kernels are the checkout's: their compiled code is copied into the
installed package's cache folder, where numba checks it against the installed source's hash,
so the test does not spend minutes compiling.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pandas as pd
import pytest
from numba.core import caching

import evpipe
from evpipe._source import _cache_folder
from tests.conftest import ROOT

POINTS = [{"ns": 80, "np": 5, "emf": 1.0, "rg": 6.0}, {"ns": 80, "np": 4, "emf": 0.251, "rg": 6.1}]
SOURCE_IGNORE = shutil.ignore_patterns(".*", "__pycache__", "*.egg-info", "build", "runs",
                                       "reports", "site", "docs", "tests", "benchmarks")


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> Path:
    """A folder holding the installed wheel (and the wheel itself under its `wheel` key)."""
    tmp = tmp_path_factory.mktemp("wheel")
    src = tmp / "src"
    shutil.copytree(ROOT, src, ignore=SOURCE_IGNORE)  # builds leave build/ behind: not here
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation",
                    "-q", "-w", str(tmp / "dist"), str(src)], check=True, capture_output=True)
    wheel = next((tmp / "dist").glob("evpipe-*.whl"))
    target = tmp / "site"
    subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "-q", "--target",
                    str(target), str(wheel)], check=True, capture_output=True)
    (target / "wheel").symlink_to(wheel)
    return target


def _share_kernels(target: Path) -> None:
    """Copy the checkout's compiled kernels to where the installed package looks for them."""
    cfg = evpipe.load_config()
    evpipe.simulate(cfg, pd.DataFrame(POINTS), traces=True)  # compiled here if not yet
    evpipe.simulate(cfg, pd.DataFrame(POINTS))
    locator = caching._CacheLocator  # NUMBA_CACHE_DIR/<folder name>_<sha1 of the folder path>
    here = _cache_folder()
    there = target / "evpipe" / "__pycache__" / here.name
    for sub in ("sim", "components", "scenarios"):
        old = here / locator.get_suitable_cache_subpath(str(ROOT / "evpipe" / sub / "x.py"))
        new = there / locator.get_suitable_cache_subpath(str(target / "evpipe" / sub / "x.py"))
        if old.is_dir():
            shutil.copytree(old, new, dirs_exist_ok=True)


def _run(site: Path, cwd: Path, *args: str, **env: str) -> subprocess.CompletedProcess:
    """A command with only the installed wheel importable (no checkout, no numba cache set)."""
    base = {k: v for k, v in os.environ.items() if not k.startswith(("NUMBA_CACHE", "PYTHON"))}
    return subprocess.run(list(args), cwd=cwd, capture_output=True, text=True, timeout=300,
                          env={**base, "PYTHONPATH": str(site), **env})


def test_wheel_ships_config_data_and_commands(site):
    names = set(zipfile.ZipFile(site / "wheel").namelist())
    assert {"evpipe/conf/config.yaml", "evpipe/conf/hydra/help/evpipe.yaml",
            "evpipe/conf/motor/pmsm_foc.yaml", "evpipe/conf/experiment/nedc_pareto.yaml",
            "evpipe/data/cycles/wltc_class3b.csv"} <= names
    checkout = {p.relative_to(ROOT).as_posix() for p in (ROOT / "evpipe").rglob("*")
                if p.suffix in (".yaml", ".csv")}
    assert checkout <= names, sorted(checkout - names)
    scripts = {p.name for p in (site / "bin").iterdir()}
    assert {"evpipe", "evpipe-query", "evpipe-report", "evpipe-vehicles",
            "evpipe-export"} <= scripts


def test_wheel_simulates_two_designs_from_outside_the_checkout(site, tmp_path):
    _share_kernels(site)
    points = "[" + ",".join(
        f"{{ns: {p['ns']}, np: {p['np']}, emf: {p['emf']}, rg: {p['rg']}, label: d{i}}}"
        for i, p in enumerate(POINTS)) + "]"
    where = _run(site, tmp_path, sys.executable, "-c", "import evpipe; print(evpipe.__file__)")
    assert where.stdout.strip() == str(site / "evpipe" / "__init__.py")
    done = _run(site, tmp_path, sys.executable, "-m", "evpipe", "+experiment=paper_default",
                f"design.points={points}", "db.url=duckdb:///wheel.duckdb", "hydra.run.dir=out")
    assert done.returncode == 0, done.stderr[-2000:]
    designs = pd.read_csv(tmp_path / "out" / "designs.csv")
    metrics = pd.read_csv(tmp_path / "out" / "metrics.csv")
    assert list(designs["label"]) == ["d0", "d1"] and (designs["status"] == "ok").all()
    here = evpipe.simulate(evpipe.load_config(["+experiment=paper_default"]), pd.DataFrame(POINTS))
    expected = here.metrics.dropna().set_index(["row", "scenario", "metric"])["value"]
    got = metrics.dropna().assign(row=metrics["design_id"].rank(method="dense").astype(int) - 1)
    got = got.set_index(["row", "scenario", "metric"])["value"]
    pd.testing.assert_series_equal(got.sort_index(), expected.sort_index(), rtol=1e-9,
                                   check_names=False)
    query = _run(site, tmp_path, str(site / "bin" / "evpipe-query"), "--db", "wheel.duckdb",
                 "--format", "csv", "SELECT count(*) AS n FROM designs")
    assert query.returncode == 0 and query.stdout.split() == ["n", "2"], query.stderr
    report = _run(site, tmp_path, str(site / "bin" / "evpipe-report"), "run=latest",
                  "db=wheel.duckdb", "out=report")
    assert report.returncode == 0, report.stderr[-2000:]
    assert report.stdout.strip() == "report/index.html"
    written = {p.name for p in (tmp_path / "report").iterdir()}
    assert {"index.html", "report.md", "traces.png"} <= written


def test_help_says_what_evpipe_is_and_lists_modes_groups_commands(site, tmp_path):
    out = _run(site, tmp_path, str(site / "bin" / "evpipe"), "--help")
    assert out.returncode == 0, out.stderr
    text = out.stdout
    assert text.startswith("evpipe: preliminary design of electric vehicles")
    for word in ("simulate", "optimize", "calibrate", "reproduce", "robustness", "verify",
                 "sensitivity", "evpipe-query", "evpipe-report", "evpipe-vehicles",
                 "evpipe-export", "motor: ", "pmsm_foc", "experiment: ", "nedc_pareto"):
        assert word in text, word


def test_shell_completion_completes_config_groups(site, tmp_path):
    script = _run(site, tmp_path, str(site / "bin" / "evpipe"), "--shell-completion",
                  "install=bash")
    assert "complete -o nospace -o default -F hydra_bash_completion evpipe" in script.stdout
    line = "evpipe mot"
    out = _run(site, tmp_path, str(site / "bin" / "evpipe"), "-sc", "query=bash",
               COMP_LINE=line, COMP_POINT=str(len(line)))
    assert out.stdout.split() == ["motor.", "motor="], out.stderr


def test_wheel_metadata_keeps_scale_out_tools_in_extras(site):
    wheel = zipfile.ZipFile(site / "wheel")
    meta = wheel.read(next(n for n in wheel.namelist() if n.endswith("METADATA"))).decode()
    requires = [line.split(":", 1)[1].strip() for line in meta.splitlines()
                if line.startswith("Requires-Dist:")]
    core = [r for r in requires if "extra ==" not in r]
    heavy = ("dask", "distributed", "psycopg", "hydra-joblib-launcher",
             "hydra-submitit-launcher", "fastsim", "mkdocs")
    assert not [r for r in core if r.lower().startswith(heavy)], core
    assert all("<" in r for r in core), [r for r in core if "<" not in r]  # upper bounds
    extras = {line.split(":", 1)[1].strip() for line in meta.splitlines()
              if line.startswith("Provides-Extra:")}
    assert {"dask", "postgres", "joblib", "slurm", "peers", "docs", "dev"} <= extras
