"""The sensing example scripts run (short) and write what they promise."""

from __future__ import annotations

import importlib.util
from pathlib import Path

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def _example(name: str):
    spec = importlib.util.spec_from_file_location(name, EXAMPLES / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_sensing_results_writes_one_row_per_sensing(tmp_path):
    doc, image = tmp_path / "sensing-results.md", tmp_path / "images" / "estimates.png"
    assert _example("sensing_results").main(["--duration", "0.3", "--scenarios", "arm-sweep", "--doc", str(doc), "--image", str(image)]) == 0
    assert image.stat().st_size > 10_000 and "images/estimates.png" in doc.read_text()
    rows = [line for line in doc.read_text().splitlines() if line.startswith("| arm-sweep |")]
    assert [row.split("|")[2].strip() for row in rows] == ["truth", "mocap-class", "GNSS-class", "mocap-class, 14-bit encoders",
                                                            "mocap-class, 20-bit encoders"]
    assert rows[0].rstrip().endswith("| - | - | - |")  # truth has no estimator
    assert "| - |" not in rows[1]


def test_noise_sweep_writes_its_table_and_figure(tmp_path):
    doc, image = tmp_path / "sweep.md", tmp_path / "images" / "sweep.png"
    sweep = _example("sensing_noise_sweep")
    assert sweep.main(["--duration", "0.3", "--densities", "0", "1e-3", "--doc", str(doc), "--image", str(image)]) == 0
    text = doc.read_text()
    assert "images/sweep.png" in text and image.stat().st_size > 10_000
    rows = [line.split("|")[1].strip() for line in text.splitlines() if "| completed |" in line]
    assert rows == ["0", "0.001"]


def test_the_noise_prediction_is_the_band_pass_noise_gain():
    sweep = _example("sensing_noise_sweep")
    gains = {"K2": [75.0] * 3, "l1": [500.0] * 3, "l2": [0.25] * 3, "eps": [0.2] * 3}
    # N k / (2 sqrt(K2 + l2)) per axis, 3 axes in quadrature.
    expected = 3 ** 0.5 * 1e-3 * 2500.0 / (2 * 75.25 ** 0.5)
    assert abs(sweep.predicted_noise(1e-3, gains) - expected) < 1e-12
