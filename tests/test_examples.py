"""The examples run (short) and write what they promise."""

from __future__ import annotations

import importlib.util
from pathlib import Path

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def _example(name: str):
    spec = importlib.util.spec_from_file_location(name, EXAMPLES / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_ablation_writes_its_table_and_figures(tmp_path):
    ablation = _example("ablation")
    doc, images = tmp_path / "results.md", tmp_path / "images"
    assert ablation.main(["--duration", "0.4", "--scenarios", "arm-sweep", "ground-takeoff", "--doc", str(doc),
                          "--images", str(images)]) == 0
    text = doc.read_text()
    world_rows = [line for line in text.splitlines() if line.startswith("| ground-takeoff |")]
    assert len(world_rows) == 3 and "## In a world" in text
    rows = [line for line in text.splitlines() if line.startswith("| arm-sweep |")]
    assert len(rows) == 4 and any("model feed-forward (oracle)" in row for row in rows)
    assert "**arm-sweep goal**" in text
    plant_rows = [line for line in text.splitlines() if line.startswith("| arm-sweep, SE(3) + observers |")]
    assert len(plant_rows) == len(ablation.PLANT_VARIANTS) and any("motors 50 ms" in row for row in plant_rows)
    assert (images / "results_arm-sweep.png").stat().st_size > 10_000
    assert "images/results_arm-sweep.png" in text
