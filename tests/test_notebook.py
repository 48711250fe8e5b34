"""examples/tutorial.ipynb runs top to bottom (nbclient, a real kernel), so it cannot rot."""

from __future__ import annotations

from pathlib import Path

import pytest

NOTEBOOK = Path(__file__).resolve().parent.parent / "examples" / "tutorial.ipynb"


def test_the_tutorial_notebook_runs_and_shows_each_step():
    nbformat = pytest.importorskip("nbformat")
    nbclient = pytest.importorskip("nbclient")
    notebook = nbformat.read(NOTEBOOK, as_version=4)
    # A failing cell raises CellExecutionError with its traceback.
    nbclient.NotebookClient(notebook, timeout=120, kernel_name="python3").execute()
    outputs = [output for cell in notebook.cells if cell.cell_type == "code" for output in cell.outputs]
    text = "".join(output.get("text", "") for output in outputs if output.output_type == "stream" and output.name == "stdout")
    assert "arm_joint_1" in text and "F_a_W = [ 0.     0.    -0.785]" in text  # the arm's weight: 0.2 kg x 9.81 / 2.5 kg
    assert "completed - completed 2.5 s" in text
    data = [output.get("data", {}) for output in outputs]
    assert any("image/png" in d for d in data), "the plot"
    pages = [d["text/html"] for d in data if "text/html" in d]
    assert pages and "<iframe srcdoc=" in pages[-1] and len(pages[-1]) > 100_000, "the inline MeshCat flight"
    assert not [output for output in outputs if output.output_type == "error"]
