"""README's *Layout* against the package: every module is listed, and the pure core
never loads PyBullet (only ``gasbench/sim/`` imports it)."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent  # the checkout, whichever gasbench is installed
PACKAGE = ROOT / "gasbench"


def _layout() -> dict[str, list[str]]:
    """README's Layout bullets about ``gasbench/``: group name -> the names listed."""
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    section = text[text.index("## Layout"):text.index("The rest of the repository")]
    groups = {}
    for m in re.finditer(r"^- \*\*([^*]+):\*\*(.*?)(?=^- |\Z)", section, flags=re.M | re.S):
        groups[m.group(1)] = re.findall(r"`([A-Za-z_/]+)`", m.group(2))
    return groups


def test_readme_layout_lists_every_module():
    listed = {name.rstrip("/") for names in _layout().values() for name in names}
    modules = {p.stem for p in PACKAGE.glob("*.py") if p.stem not in ("__init__", "__main__")}
    packages = {p.parent.name for p in PACKAGE.glob("*/__init__.py")}
    assert modules | packages == listed


@pytest.mark.parametrize("module", [m.rstrip("/") for m in _layout()["pure core"]])
def test_pure_core_imports_no_pybullet(module):
    code = (f"import sys, gasbench.{module}; "
            "bad = sorted(m for m in sys.modules if m.split('.')[0] == 'pybullet' or m.startswith('gasbench.sim')); "
            "assert not bad, bad")
    subprocess.run([sys.executable, "-c", code], check=True)


def test_the_cli_starts_and_plans_without_loading_pandas_or_matplotlib(tmp_path):
    """Start-up is most of a short command's time: the parser (which lists the
    benchmarks, sweep and compare) and a `plan` without --out load neither pandas nor
    matplotlib, which cost ~0.7 s of imports; `plan --out` loads matplotlib for plan.png."""
    code = ("import sys; from gasbench.cli import main; rc = main(sys.argv[1:]); "
            "print(rc, 'pandas' in sys.modules, 'matplotlib' in sys.modules)")

    def loaded(*argv: str) -> str:
        out = subprocess.run([sys.executable, "-c", code, *argv], check=True, capture_output=True, text=True).stdout
        return out.splitlines()[-1]

    assert loaded("scenarios") == "0 False False"
    assert loaded("plan", "random-8") == "0 False False"
    assert loaded("plan", "random-8", "--out", str(tmp_path / "p")).endswith(" True")  # plan.png
