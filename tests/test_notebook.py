"""The example notebook runs headless from top to bottom without an error, by the command the
README and the notebook give (``jupyter execute``: nbclient, the project venv's ipykernel, its
default inline backend), flying the nominal twice, and every figure cell shows its figure once;
the interactive front end they name starts."""

import os
import re
import subprocess
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
NOTEBOOK = os.path.join(ROOT, "examples", "notebooks", "descent.ipynb")
FIGURE_CELL = re.compile(r"plt\.show\(\)|\.plot\(\"")  # pyplot figures and run.plot(...)


DOCUMENTED = '`./atlas python -m jupyter execute examples/notebooks/descent.ipynb --output "$PWD/runs/descent"`'


@pytest.mark.slow
def test_descent_notebook_executes_and_shows_every_figure(tmp_path):
    import nbformat

    # GIVEN the command the README gives (./atlas python is this interpreter and environment)
    assert DOCUMENTED in open(os.path.join(ROOT, "README.md")).read()
    env = {k: v for k, v in os.environ.items() if k != "MPLBACKEND"}  # the kernel's own (inline) backend
    env["ATLAS_RUNS_DIR"] = str(tmp_path / "runs")
    out = tmp_path / "descent"
    r = subprocess.run(
        [sys.executable, "-m", "jupyter", "execute", NOTEBOOK, "--output", str(out)],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert r.returncode == 0, r.stderr[-3000:]
    nb = nbformat.read(str(out) + ".ipynb", as_version=4)
    code = [c for c in nb.cells if c.cell_type == "code"]
    outputs = [o for c in code for o in c.get("outputs", [])]
    assert not [o for o in outputs if o.output_type == "error"]
    text = "".join(o.get("text", "") for o in outputs if o.output_type == "stream")
    assert text.count("landed") >= 2
    assert len(os.listdir(tmp_path / "runs")) == 2
    figure_cells = [c for c in code if FIGURE_CELL.search(c.source)]
    assert len(figure_cells) >= 3
    for c in figure_cells:
        images = [o for o in c.outputs if "image/png" in o.get("data", {})]
        assert len(images) == 1, f"figure cell shows {len(images)} images:\n{c.source}"


def test_the_interactive_front_end_the_docs_name_is_installed():
    r = subprocess.run(
        [sys.executable, "-m", "jupyter", "lab", "--version"], capture_output=True, text=True, timeout=120
    )
    assert r.returncode == 0 and r.stdout.strip().split(".")[0].isdigit(), r.stderr
