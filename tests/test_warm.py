"""Ready in seconds: the numba cache folder, the compile notice, `python -m evpipe.warm` and
what a start imports."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from evpipe import _source
from evpipe._source import _cache_folder, physics_digest, user_cache
from tests.conftest import ROOT

NOTICE = "evpipe: compiling the simulation kernel"
#: Libraries and evpipe packages only some modes use: each costs a cached start 0.1-3 s.
MODE_ONLY = ("matplotlib", "pymoo", "SALib", "scipy.stats", "dask", "distributed",
             "evpipe.optimize", "evpipe.report", "evpipe.decision", "evpipe.calibrate",
             "evpipe.paper")


def _run(module: str, *args: str, cwd: Path = ROOT, **env: str) -> subprocess.CompletedProcess:
    base = {k: v for k, v in os.environ.items() if not k.startswith("NUMBA_CACHE")}
    return subprocess.run([sys.executable, "-m", module, *args], cwd=cwd, text=True,
                          capture_output=True, timeout=1200, env={**base, **env})


def _warm(*args: str, **env: str) -> subprocess.CompletedProcess:
    return _run("evpipe.warm", *args, **env)


def _name() -> str:
    return f"numba-{physics_digest()[:16]}"


def test_cache_folder_is_in_the_package_when_writable(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert _cache_folder(tmp_path / "pkg") == tmp_path / "pkg" / "__pycache__" / _name()
    assert not (tmp_path / "xdg").exists()


def test_read_only_install_falls_back_to_the_user_cache(tmp_path, monkeypatch):
    (tmp_path / "pkg").write_text("")  # no folder can be made under a file, whoever runs this
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    folder = _cache_folder(tmp_path / "pkg")
    assert folder == tmp_path / "xdg" / "evpipe" / _name() and folder.is_dir()
    monkeypatch.setenv("XDG_CACHE_HOME", "relative")  # not absolute: ignored, as XDG says
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert user_cache() == tmp_path / "home" / ".cache" / "evpipe"


def test_a_new_digest_prunes_older_cache_folders_beside_it(tmp_path):
    cache = tmp_path / "pkg" / "__pycache__"
    old = cache / "numba-0123456789abcdef"
    (old / "sim_x").mkdir(parents=True)
    (old / "sim_x" / "kernel.f-1.py311.nbi").write_bytes(b"old")
    other = cache / "numba-notadigest"  # not a digest folder: left alone
    other.mkdir()
    (cache / "module.cpython-311.pyc").write_bytes(b"")
    folder = _cache_folder(tmp_path / "pkg")
    assert folder.is_dir() and not old.exists()
    assert other.is_dir() and (cache / "module.cpython-311.pyc").exists()
    old.mkdir()  # the current folder already exists: nothing is pruned
    assert _cache_folder(tmp_path / "pkg") == folder and old.is_dir()


def test_warm_refuses_an_unknown_strategy_in_one_line():
    out = _warm("forward", "turbo")
    assert out.returncode == 2 and out.stdout == ""
    assert out.stderr == ("evpipe.warm: unknown strategy 'turbo'; choose from forward, fast, "
                          "pmsm_abc\n")


def test_notice_names_the_variant_once_per_process(monkeypatch, capsys):
    """The listener speaks on a compile of evpipe code only, once per variant."""
    from numba.core import event

    monkeypatch.setattr(_source, "announced", set())
    monkeypatch.setattr(_source, "_said", set())
    dispatcher = type("D", (), {"py_func": _cache_folder})()
    _source.compile_notice("forward")
    for _ in range(3):
        with event.trigger_event("numba:compile", data={"dispatcher": dispatcher}):
            pass
    foreign = type("D", (), {"py_func": Path.cwd})()
    _source.compile_notice("fast")
    with event.trigger_event("numba:compile", data={"dispatcher": foreign}):
        pass
    err = capsys.readouterr().err.splitlines()
    assert err == [f"{NOTICE} (forward) for this machine, once; usually "
                   f"{_source.usual('forward')}"]


def test_notice_names_each_kernel_a_strategy_compiles(monkeypatch, capsys):
    """The fast strategy's two kernels get a line each, with their own usual time; functions
    compiled inside a kernel's compilation (its callees) add none."""
    from numba.core import event

    from evpipe.sim import fast, kernel

    monkeypatch.setattr(_source, "announced", set())
    monkeypatch.setattr(_source, "_said", set())
    quasi_static = type("D", (), {"py_func": fast.cycle_batch.py_func})()
    forward = type("D", (), {"py_func": kernel.simulate_batch})()
    _source.compile_notice("fast")
    with event.trigger_event("numba:compile", data={"dispatcher": quasi_static}):
        with event.trigger_event("numba:compile", data={"dispatcher": forward}):
            pass  # a callee: part of the quasi-static pass's compilation
    with event.trigger_event("numba:compile", data={"dispatcher": forward}):
        pass
    err = capsys.readouterr().err.splitlines()
    assert err == [f"{NOTICE} (fast) for this machine, once; usually {_source.usual('fast')}",
                   f"{NOTICE} (forward) for this machine, once; usually "
                   f"{_source.usual('forward')}"]
    assert _source.usual("fast") == "~60 s" and _source.usual("forward") == "~5 min"
    assert _source.announced == {"fast"}


@pytest.mark.slow
def test_warm_compiles_with_one_notice_then_starts_from_the_cache(tmp_path):
    """One compile of the cheapest variant into an empty cache folder, then cached starts:
    warm again, and the app over the paper's performance tests."""
    cache = str(tmp_path / "numba")
    cold = _warm("pmsm_abc", NUMBA_CACHE_DIR=cache)
    assert cold.returncode == 0, cold.stderr[-2000:]
    assert cold.stderr.count(NOTICE) == 1 and f"{NOTICE} (pmsm_abc)" in cold.stderr
    assert cold.stdout.startswith("pmsm_abc: ") and cold.stdout.endswith(" s (compiled)\n")
    assert list(Path(cache).rglob("*.nbi")), "numba wrote no cache index"
    again = _warm("pmsm_abc", NUMBA_CACHE_DIR=cache)
    assert again.returncode == 0 and NOTICE not in again.stderr, again.stderr[-2000:]
    assert again.stdout.endswith(" s (cached)\n")
    study = _run("evpipe", "+experiment=paper_default", "motor=pmsm_abc", "scenario=[]",
                 "db.url=duckdb:///abc.duckdb", "hydra.run.dir=out", cwd=tmp_path,
                 NUMBA_CACHE_DIR=cache)  # the real tests' durations: the same kernel
    assert study.returncode == 0 and NOTICE not in study.stderr, study.stderr[-2000:]
    assert (tmp_path / "out" / "metrics.csv").exists()


def test_a_start_imports_only_what_every_run_needs():
    """`import evpipe` loads none of the simulator until it is used; `evpipe.simulate` (what a
    dask worker or a script needs to simulate) loads neither Hydra nor the database; the command
    line loads none of the libraries only some modes use."""
    code = ("import json, sys; import evpipe; bare = set(sys.modules); evpipe.simulate; "
            "lib = set(sys.modules); import evpipe.app; "
            "print(json.dumps([sorted(bare), sorted(lib), sorted(sys.modules)]))")
    done = subprocess.run([sys.executable, "-c", code], cwd=ROOT, text=True,
                          capture_output=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    bare, lib, app = map(set, json.loads(done.stdout))
    assert not bare & {"numba", "pandas", "evpipe.sim.api"}
    assert {"numba", "pandas", "evpipe.sim.api"} <= lib and "hydra" in app
    assert not lib & {"hydra", "sqlalchemy", "duckdb", *MODE_ONLY}
    assert not app & set(MODE_ONLY)


@pytest.mark.parametrize("given", [None, "ACTIVE"])
def test_kernel_threads_sleep_while_they_wait_unless_the_user_says_otherwise(given):
    """Spinning OpenMP threads took 3x the wall time of a study on a shared 2-core machine."""
    env = {k: v for k, v in os.environ.items() if k != "OMP_WAIT_POLICY"}
    if given:
        env["OMP_WAIT_POLICY"] = given
    code = "import os, evpipe; print(os.environ['OMP_WAIT_POLICY'])"
    done = subprocess.run([sys.executable, "-c", code], cwd=ROOT, text=True, env=env,
                          capture_output=True, timeout=300)
    assert done.stdout.strip() == (given or "PASSIVE"), done.stderr[-2000:]
