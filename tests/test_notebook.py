"""The notebook runs headless, top to bottom, against the public API; it is kept without outputs."""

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


def test_notebook_executes(tmp_path):
    nb = nbformat.read(NOTEBOOK, as_version=4)
    NotebookClient(nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}}).execute()
    text = "\n".join(o.get("text", "") for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", []))
    assert "closed loop stable: True" in text
    assert "robot disturbance IAE ratio" in text
    assert "(violated)" in text and "(feasible)" in text
