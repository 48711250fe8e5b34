"""Observer error against gyro noise density: arm-sweep under SE(3) + observers, mocap-class
fixes, 20-bit encoders (so that the gyro is the only noise the torque observer sees).

    python examples/sensing_noise_sweep.py   # writes docs/sensing-sweep.md and
                                             # docs/images/sensing_gyro_sweep.png (~2-3 min)

A plain loop over runs (the `sweep` command is being built separately).  Beside the
measured T_hat error it draws the linear prediction for the torque observer
(docs/sensing.md): gyro white noise of density N reaches T_hat through
G(s) = k s / ((s + l2)(s + K2) + k), k = l1 / eps, whose noise gain gives
sigma_T = N k / (2 sqrt(K2 + l2)); the prediction is sqrt(floor^2 + sigma_T^2), floor
the error with an ideal gyro.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import time
from pathlib import Path

import numpy as np

from aerialmanip import __version__, scenarios
from aerialmanip.sensing import EncoderParams, preset
from aerialmanip.sensing.params import icm42688p_gyro
from aerialmanip.sensing.report import estimator_summary
from aerialmanip.sim.simulator import Simulator
from aerialmanip.sim.summary import summarize

ROOT = Path(__file__).resolve().parent.parent
DENSITIES = (0.0, 1e-5, icm42688p_gyro().noise_density, 2e-4, 5e-4, 1e-3, 2e-3, 5e-3)
"""rad/s/sqrt(Hz): an ideal gyro, then up to 100x the ICM-42688-P's 4.9e-5."""


def run(density: float, duration: float) -> dict:
    base = preset("mocap")
    gyro = dataclasses.replace(base.imu.gyro, noise_density=density)
    sensing = dataclasses.replace(base, imu=dataclasses.replace(base.imu, gyro=gyro), encoders=EncoderParams(counts_per_turn=2 ** 20))
    scenario = scenarios.get("arm-sweep").replace(controller="se3", compensation="observer", sensing=sensing, duration=duration)
    scenario = scenario.replace(transient=min(scenario.transient, duration / 2))
    result = Simulator(scenario).run()
    row = {"density": density, "status": result.status.value, **summarize(result), **estimator_summary(result.channels, scenario.transient)}
    row["torque_gains"] = result.meta["gains"]["torque_observer"]
    print(f"N = {density:8.2e} rad/s/sqrt(Hz)  {row['status']:9s}  F {row['force_observer_rmse_m_s2']:.4f}  T {row['torque_observer_rmse_rad_s2']:.4f}"
          f"  w RMSE {row['angular_velocity_rmse_rad_s']:.4f}", flush=True)
    return row


def predicted_noise(density: float, gains: dict) -> float:
    """sigma_T (rad/s^2, per axis RMS summed over 3 axes as the summary does) from the linear loop."""
    per_axis = [density * (l1 / eps) / (2.0 * math.sqrt(K2 + l2))
                for K2, l1, l2, eps in zip(gains["K2"], gains["l1"], gains["l2"], gains["eps"])]
    return float(math.sqrt(sum(x ** 2 for x in per_axis)))


def figure(rows: list[dict], path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    noisy = [row for row in rows if row["density"] > 0]
    floor = next((row["torque_observer_rmse_rad_s2"] for row in rows if row["density"] == 0), 0.0)
    densities = np.array([row["density"] for row in noisy])
    fig, ax = plt.subplots(figsize=(7, 4.5))
    ax.loglog(densities, [row["torque_observer_rmse_rad_s2"] for row in noisy], "o-", label="T_hat RMSE, measured (rad/s^2)")
    grid = np.geomspace(densities.min(), densities.max(), 50)
    gains = noisy[0]["torque_gains"]
    ax.loglog(grid, [math.sqrt(floor ** 2 + predicted_noise(n, gains) ** 2) for n in grid], "--",
              label="T_hat, linear prediction sqrt(floor^2 + sigma_T^2)")
    ax.loglog(densities, [row["force_observer_rmse_m_s2"] for row in noisy], "s-", label="F_hat RMSE, measured (m/s^2)")
    ax.axvline(icm42688p_gyro().noise_density, color="grey", linestyle=":", label="ICM-42688-P (2.8 mdps/sqrt(Hz))")
    ax.axhline(floor, color="k", linewidth=0.8, label=f"T_hat RMSE with an ideal gyro ({floor:.3g})")
    ax.set_xlabel("gyro noise density N (rad/s/sqrt(Hz))")
    ax.set_ylabel("observer RMSE after the transient")
    ax.set_title("arm-sweep, SE(3) + observers, mocap-class fixes, 20-bit encoders")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def document(rows: list[dict], command: str, wall: float, image: str) -> str:
    lines = ["| gyro N (rad/s/sqrt(Hz)) | status | T_hat RMSE (rad/s^2) | predicted sigma_T alone | F_hat RMSE (m/s^2) "
             "| angular-velocity RMSE (rad/s) | position RMSE (cm) | estimator attitude RMSE (deg) |", "|---|---|---|---|---|---|---|---|"]
    for row in rows:
        lines.append(f"| {row['density']:.3g} | {row['status']} | {row['torque_observer_rmse_rad_s2']:.3g} | {predicted_noise(row['density'], row['torque_gains']):.3g} "
                     f"| {row['force_observer_rmse_m_s2']:.3g} | {row['angular_velocity_rmse_rad_s']:.3g} | {row['position_rmse_m'] * 100:.3g} "
                     f"| {row['estimator_attitude_rmse_deg']:.3g} |")
    table = "\n".join(lines)
    return f"""# Sensing sweep: observer error against gyro noise density

Generated by `{command}` (aerialmanip {__version__}, {wall:.0f} s). arm-sweep under SE(3) +
observers; mocap-class fixes, ICM-42688-P accelerometer, 20-bit encoders; only the gyro's
white-noise density changes (its bias terms stay the datasheet's). The prediction column
is the linear torque-observer noise alone (docs/sensing.md).

![observer error against gyro noise]({image})

{table}
"""


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=8.0, help="simulated s per run (default 8)")
    parser.add_argument("--densities", type=float, nargs="+", default=list(DENSITIES))
    parser.add_argument("--doc", type=Path, default=ROOT / "docs" / "sensing-sweep.md")
    parser.add_argument("--image", type=Path, default=ROOT / "docs" / "images" / "sensing_gyro_sweep.png")
    args = parser.parse_args(argv)
    started = time.perf_counter()
    rows = [run(density, args.duration) for density in args.densities]
    figure(rows, args.image)
    command = "python examples/sensing_noise_sweep.py" + (" " + " ".join(argv) if argv else "")
    try:
        image = str(args.image.relative_to(args.doc.parent))
    except ValueError:
        image = str(args.image)
    args.doc.write_text(document(rows, command, time.perf_counter() - started, image))
    print(f"wrote {args.doc} and {args.image}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
