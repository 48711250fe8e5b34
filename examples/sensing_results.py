"""The observers judged under noise: arm-sweep and thesis-4.1 under SE(3) + observers, with
the stack reading the truth, mocap-class or GNSS-class sensors (and two encoder variants).

    python examples/sensing_results.py      # writes docs/sensing-results.md and
                                            # docs/images/sensing_estimates.png (~3-5 min)

Every number is computed here from the logged truth of each run: the plant's position
against the reference, the observers' F_hat and T_hat against the arm's true reaction
(RNEA on the plant), the estimator's errors against the plant's state.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import numpy as np

from aerialmanip import __version__, scenarios
from aerialmanip.sensing import EncoderParams, SensingConfig, preset
from aerialmanip.sensing.report import estimator_summary
from aerialmanip.sim.simulator import Simulator
from aerialmanip.sim.summary import summarize

ROOT = Path(__file__).resolve().parent.parent
SCENARIOS = ("arm-sweep", "thesis-4.1")


def _encoders(counts: int) -> SensingConfig:
    return dataclasses.replace(preset("mocap"), encoders=EncoderParams(counts_per_turn=counts))


CONFIGURATIONS = (
    ("truth", SensingConfig()),
    ("mocap-class", preset("mocap")),
    ("GNSS-class", preset("gnss")),
    ("mocap-class, 14-bit encoders", _encoders(2 ** 14)),
    ("mocap-class, 20-bit encoders", _encoders(2 ** 20)),
)


def torque_jitter(result) -> float:
    """RMS of the true arm torque T_true_B minus its 105 ms centred moving average, rad/s^2:
    the part of the disturbance faster than any observer here can follow."""
    T = result.T_true_B
    window = 21
    kernel = np.ones(window) / window
    smooth = np.column_stack([np.convolve(T[:, i], kernel, mode="same") for i in range(3)])
    inner = slice(window, len(T) - window)
    return float(np.sqrt(np.mean(np.sum((T - smooth)[inner] ** 2, axis=1))))


def run_all(duration: float | None = None, names=SCENARIOS) -> tuple[list[dict], dict]:
    """The table's rows, and the results by (scenario, sensing label) for the figure."""
    rows, results = [], {}
    for name in names:
        for label, sensing in CONFIGURATIONS:
            scenario = scenarios.get(name).replace(controller="se3", compensation="observer", sensing=sensing)
            if duration is not None:
                scenario = scenario.replace(duration=min(duration, scenario.duration), transient=min(scenario.transient, duration / 2))
            result = Simulator(scenario).run()
            results[name, label] = result
            row = {"scenario": name, "sensing": label, "status": result.status.value, **summarize(result),
                   **estimator_summary(result.channels, scenario.transient), "torque_jitter": torque_jitter(result)}
            rows.append(row)
            print(f"{name:11s} {label:30s} {row['status']:9s} pos {row['position_rmse_m'] * 100:6.2f} cm  F {row['force_observer_rmse_m_s2']:.3f}"
                  f"  T {row['torque_observer_rmse_rad_s2']:.3f}  wall {row['wall_time_s']:.1f} s", flush=True)
    return rows, results


def figure(results: dict, scenario: str, path: Path) -> Path:
    """Estimator errors with their 3-sigma bounds (mocap, GNSS) and the arm torque the
    torque observer is after, truth against mocap-class sensing."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 1, figsize=(8, 8.5))
    for ax, label, scale, unit in ((axes[0], "mocap-class", 1e3, "mm"), (axes[1], "GNSS-class", 1.0, "m")):
        channels = results[scenario, label].channels
        t, error, sigma = channels["est_t"], channels["est_error"][:, :3] * scale, channels["est_sigma"][:, :3] * scale
        for axis, color in zip(range(3), ("C0", "C1", "C2")):
            ax.plot(t, error[:, axis], color=color, linewidth=0.7, label=f"{'xyz'[axis]} error")
            ax.fill_between(t, -3 * sigma[:, axis], 3 * sigma[:, axis], color=color, alpha=0.12, linewidth=0)
        settled = t >= min(0.5, t[-1] / 2)  # the scale of the flight, not of the start's 2 cm uncertainty
        ax.set_ylim(-4 * sigma[settled].max(), 4 * sigma[settled].max())
        ax.set_ylabel(f"position error ({unit})")
        ax.set_title(f"{scenario}, {label}: estimator position error and its 3-sigma band")
        ax.legend(fontsize=7, ncol=3, loc="upper right")
    ax = axes[2]
    for label, color in (("mocap-class", "C3"), ("truth", "k")):
        result = results[scenario, label]
        ax.plot(result.t, result.T_true_B[:, 1], color=color, linewidth=0.6, alpha=0.6, label=f"T_y true ({label})")
        ax.plot(result.t, result.T_hat_B[:, 1], color=color, linewidth=1.2, linestyle="--", label=f"T_y estimate ({label})")
    ax.set_ylabel("T_y (rad/s^2)")
    ax.set_xlabel("t (s)")
    ax.set_title("the arm's torque on the body: with 4096-count encoders the truth itself jitters")
    ax.legend(fontsize=7, ncol=2, loc="upper right")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def _value(row: dict, key: str, scale: float = 1.0, form: str = "{:.3g}") -> str:
    value = row.get(key)
    if value is None:
        return "-"
    if isinstance(value, list):
        return " / ".join(form.format(v * scale) for v in value)
    return form.format(value * scale)


def table(rows: list[dict]) -> str:
    lines = [
        "| scenario | sensing | position RMSE (cm) | F_hat RMSE (m/s^2) | T_hat RMSE (rad/s^2) | true-torque jitter (rad/s^2) "
        "| joint RMSE (deg) | estimator position RMSE (cm) | estimator attitude RMSE (deg) | NEES mean (15 states) |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for row in rows:
        lines.append(
            f"| {row['scenario']} | {row['sensing']} | {_value(row, 'position_rmse_m', 100)} | {_value(row, 'force_observer_rmse_m_s2')} "
            f"| {_value(row, 'torque_observer_rmse_rad_s2')} | {_value(row, 'torque_jitter')} | {_value(row, 'joint_rmse_deg')} "
            f"| {_value(row, 'estimator_position_rmse_m', 100)} | {_value(row, 'estimator_attitude_rmse_deg')} | {_value(row, 'estimator_nees_mean')} |"
        )
    return "\n".join(lines)


def document(rows: list[dict], command: str, wall: float, image: str | None = None) -> str:
    picture = f"\n![estimator errors and the arm torque]({image})\n" if image else ""
    return f"""# Sensing results: the observers under noise

Generated by `{command}` (aerialmanip {__version__}, {wall:.0f} s). Every run is the
named scenario under the SE(3) controller with the observers' compensation; only what
the stack reads changes (docs/sensing.md). Position RMSE: the plant's true position
against the reference, 3D, whole run. F_hat / T_hat RMSE: the observers' estimates
against the arm's true reaction (RNEA on the plant), after the scenario's transient.
True-torque jitter: RMS of the true T minus its 105 ms moving average (the part of the
disturbance no observer here can follow). Estimator columns: the error-state Kalman
filter against the plant, after the transient (NEES: 15 is consistent). Why the
observers degrade, and what recovers them: docs/sensing.md.

{table(rows)}
{picture}"""


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, help="shorten every run, s (for tests)")
    parser.add_argument("--scenarios", nargs="+", default=list(SCENARIOS))
    parser.add_argument("--doc", type=Path, default=ROOT / "docs" / "sensing-results.md")
    parser.add_argument("--image", type=Path, default=ROOT / "docs" / "images" / "sensing_estimates.png")
    args = parser.parse_args(argv)
    started = time.perf_counter()
    rows, results = run_all(args.duration, args.scenarios)
    figure_scenario = "thesis-4.1" if "thesis-4.1" in args.scenarios else args.scenarios[0]
    figure(results, figure_scenario, args.image)
    try:
        image = str(args.image.relative_to(args.doc.parent))
    except ValueError:
        image = str(args.image)
    command = "python examples/sensing_results.py" + (" " + " ".join(argv) if argv else "")
    args.doc.write_text(document(rows, command, time.perf_counter() - started, image))
    print(f"wrote {args.doc} and {args.image}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
