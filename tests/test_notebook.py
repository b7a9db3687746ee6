"""The example notebook runs headless from top to bottom without an error (nbclient, the
project venv's ipykernel, its default inline backend), flying the nominal twice, and every
figure cell shows its figure once."""
import os
import re

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
NOTEBOOK = os.path.join(ROOT, "examples", "notebooks", "descent.ipynb")
FIGURE_CELL = re.compile(r"plt\.show\(\)|\.plot\(\"")      # pyplot figures and run.plot(...)


@pytest.mark.slow
def test_descent_notebook_executes_and_shows_every_figure(tmp_path, monkeypatch):
    import nbformat
    from nbclient import NotebookClient
    monkeypatch.setenv("ATLAS_RUNS_DIR", str(tmp_path / "runs"))
    monkeypatch.delenv("MPLBACKEND", raising=False)        # the kernel's own (inline) backend
    nb = nbformat.read(NOTEBOOK, as_version=4)
    NotebookClient(nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": ROOT}}).execute()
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
