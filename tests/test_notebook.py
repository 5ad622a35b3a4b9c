"""The notebook runs headless, top to bottom, against the public API, with its figures inline;
it is kept without outputs (open it with ``uv run --with jupyterlab jupyter lab …``)."""

from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

NOTEBOOK = Path(__file__).resolve().parents[1] / "notebooks" / "explore_q_design.ipynb"


def test_notebook_outputs_are_stripped():
    nb = nbformat.read(NOTEBOOK, as_version=4)
    assert all(not c.get("outputs") and c.get("execution_count") is None for c in nb.cells if c.cell_type == "code")


def test_notebook_imports_only_the_public_api():
    text = NOTEBOOK.read_text()
    assert "from qsynth." not in text and "import qsynth." not in text
    assert "._" not in text.replace("qs.lti.", "")


def test_notebook_uses_the_inline_backend():
    """Interactive use shows the figures; a forced Agg backend would only ever save them."""
    nb = nbformat.read(NOTEBOOK, as_version=4)
    first = next(c for c in nb.cells if c.cell_type == "code")
    assert first.source.lstrip().startswith("%matplotlib inline")
    assert 'matplotlib.use("Agg")' not in NOTEBOOK.read_text()


@pytest.mark.slow  # the whole notebook in a kernel, end to end (its structure is checked above)
def test_notebook_executes(tmp_path):
    nb = nbformat.read(NOTEBOOK, as_version=4)
    NotebookClient(nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}}).execute()
    figures = [c for c in nb.cells if c.cell_type == "code" and "plt.subplots" in c.source]
    assert len(figures) == 3
    for c in figures:  # every plotting cell's executed output holds its figure
        assert any("image/png" in o.get("data", {}) for o in c.get("outputs", [])), c.source[:60]
    text = "\n".join(o.get("text", "") for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", []))
    assert "closed loop stable: True" in text
    assert "robot disturbance IAE ratio" in text
    assert "(violated)" in text and "(feasible)" in text
