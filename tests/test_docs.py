"""The documented Python examples run as written (README and docs/python-api.md)."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from tests.conftest import ROOT, docs_page, needs_extra


def python_blocks(text: str) -> list[str]:
    return re.findall(r"```python\n(.*?)```", text, re.DOTALL)


def run_blocks(blocks: list[str], source: str) -> dict:
    namespace: dict = {}
    for block in blocks:
        exec(compile(block, source, "exec"), namespace)
    return namespace


def test_readme_python_example_runs(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    ns = run_blocks(python_blocks((ROOT / "README.md").read_text()), "README.md")
    wide = ns["res"].wide()
    assert list(wide.index) == ["a", "b"]
    assert wide.loc["b", "udds.energy_wh_per_km"] > wide.loc["a", "udds.energy_wh_per_km"] * 0.5


def test_python_api_page_runs_as_written(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    blocks = python_blocks(docs_page("python-api"))
    assert len(blocks) >= 5
    ns = run_blocks(blocks, "docs/python-api.md")
    assert list(ns["wide"].index) == ["default", "optimum"]
    assert ns["wide"].loc["optimum", "battery_mass_kg"] == pytest.approx(80 * 4 * 0.496)
    assert list(ns["res"].traces["label"].unique()) == ["a", "b"]
    assert set(ns["res"].traces["scenario"]) == {"udds"}
    assert ns["F"].shape == (2, 4) and ns["G"].shape[0] == 2
    assert len(ns["store"].designs(ns["run_id"])) == 16
    assert ns["path"] == Path("reports") / "nedc_pareto" / ns["run_id"] / "index.html"
    assert (tmp_path / ns["path"]).is_file()
    assert set(ns["picks"]["rule"]) == set(ns["study"].decision)  # a pick or why none


@needs_extra("docs", "mkdocs")
def test_documentation_site_builds_strictly(tmp_path):
    """Every page in the nav, every link and anchor resolves (`make docs`)."""
    done = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "-q", "-d",
                           str(tmp_path / "site")], cwd=ROOT, capture_output=True, text=True,
                          timeout=300, env={**os.environ, "NO_MKDOCS_2_WARNING": "1"})
    assert done.returncode == 0, done.stderr[-3000:]
    assert (tmp_path / "site" / "python-api" / "index.html").is_file()
