"""The version is written once (src/linbtf/version.py) and every place that shows it agrees."""

from __future__ import annotations

import os
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import linbtf
from linbtf import version

ROOT = Path(__file__).resolve().parents[1]
# PEP 440 public versions: release segment, optional pre/post/dev parts.
PEP440 = re.compile(r"^\d+(\.\d+)*((a|b|rc)\d+)?(\.post\d+)?(\.dev\d+)?$")


def _cli_version() -> str:
    out = subprocess.run(
        [sys.executable, "-m", "linbtf.cli", "--version"],
        capture_output=True,
        text=True,
        check=True,
        env={**os.environ, "PYTHONPATH": str(ROOT / "src")},
    )
    return out.stdout.strip()


def _agree(package_version: str, cli_output: str) -> bool:
    return bool(PEP440.match(package_version)) and cli_output == f"linbtf {package_version}"


def test_package_and_cli_agree():
    assert linbtf.__version__ is version.__version__
    assert _agree(linbtf.__version__, _cli_version()), (linbtf.__version__, _cli_version())


def test_pyproject_reads_the_one_source():
    meta = tomllib.loads((ROOT / "pyproject.toml").read_text())
    project = meta["project"]
    assert "version" not in project, "a second, static version in pyproject.toml"
    assert "version" in project["dynamic"]
    assert meta["tool"]["setuptools"]["dynamic"]["version"] == {"attr": "linbtf.version.__version__"}


def test_changelog_names_the_version():
    # The newest entry of CHANGELOG.md is the version being released (dated, or "unreleased").
    heads = re.findall(r"^## (\S+)", (ROOT / "CHANGELOG.md").read_text(), flags=re.M)
    assert heads and heads[0] == linbtf.__version__, heads[:2]


def test_a_version_mismatch_is_caught():
    # Negative controls: another version on the command line, or the never-installed fallback.
    assert not _agree("0.2.0", "linbtf 0.1.0")
    assert not _agree("0+unknown", "linbtf 0+unknown")
    assert not _agree("0.2.0-unreleased", "linbtf 0.2.0-unreleased")
