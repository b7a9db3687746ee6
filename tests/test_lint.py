"""The tree is ruff-clean: lint and format, with the rule set of pyproject.toml ([tool.ruff])."""

from __future__ import annotations

import subprocess
import sys

from tests.helpers import ROOT


def _ruff(*args):
    return subprocess.run([sys.executable, "-m", "ruff", *args], cwd=ROOT, capture_output=True, text=True, timeout=120)


def test_ruff_lint_is_clean():
    r = _ruff("check", "--no-cache", "--output-format", "concise", ".")
    assert r.returncode == 0, (
        f"ruff check found problems (fix with `./atlas python -m ruff check --fix .`):\n{r.stdout}{r.stderr}"
    )


def test_ruff_format_is_clean():
    r = _ruff("format", "--no-cache", "--check", ".")
    assert r.returncode == 0, f"files not formatted (`./atlas python -m ruff format .`):\n{r.stdout}{r.stderr}"
