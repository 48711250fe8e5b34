"""What the observers buy: four scenarios under four controllers, as one table and one figure each.

    python examples/ablation.py            # writes docs/results.md and docs/images/results_*.png (~1 min)

Configurations: the thesis controller (eqs 3.5-3.6, observers compensated); SE(3)
without compensation; SE(3) with the observers' estimates; SE(3) with the model's
exact arm reaction (an oracle, for comparison: no real vehicle has it).

A second table flies SE(3) + observers with the plant effects of
:mod:`aerialmanip.sim.plant_effects` (motor lag, body drag) that the stack does not
model: what they cost.  A third flies the world scenarios (docs/world.md) under SE(3)
without compensation, with the observers and with the model's arm reaction: landing,
pushing and placing.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from aerialmanip import __version__, scenarios
from aerialmanip.sim.simulator import Simulator
from aerialmanip.sim.summary import summarize

ROOT = Path(__file__).resolve().parent.parent
SCENARIOS = ("thesis-4.1", "thesis-4.2", "arm-sweep", "figure8-grasp")
CONFIGURATIONS = (
    ("thesis", "observer", "thesis controller + observers"),
    ("se3", "none", "SE(3), no compensation"),
    ("se3", "observer", "SE(3) + observers"),
    ("se3", "model", "SE(3) + model feed-forward (oracle)"),
)

WORLD_SCENARIOS = ("ground-takeoff", "pick-and-place", "wall-push")
WORLD_CONFIGURATIONS = CONFIGURATIONS[1:]  # SE(3): the thesis controller regulates z only

PLANT_SCENARIOS = ("arm-sweep", "figure8-grasp")
PLANT_VARIANTS = (
    ("ideal rotors, no drag", None),
    ("motors 12.5 / 25 ms (PX4 SITL's iris)", {"motor_time_constant": 0.0125, "motor_time_constant_down": 0.025}),
    ("motors 50 ms", {"motor_time_constant": 0.05}),
    ("drag 0.3 / 0.3 / 0.5 N s/m", {"drag_B": [0.3, 0.3, 0.5]}),
    ("motors 12.5 / 25 ms + drag", {"motor_time_constant": 0.0125, "motor_time_constant_down": 0.025, "drag_B": [0.3, 0.3, 0.5]}),
)


def run_plant_effects(duration: float | None = None, names=PLANT_SCENARIOS) -> dict:
    """{scenario: {variant: summary}} for SE(3) + observers with each plant variant."""
    runs: dict = {}
    for name in names:
        runs[name] = {}
        for label, plant in PLANT_VARIANTS:
            scenario = scenarios.get(name).replace(controller="se3", compensation="observer", plant=plant)
            if duration is not None:
                scenario = scenario.replace(duration=min(duration, scenario.duration))
            summary = summarize(Simulator(scenario).run())
            runs[name][label] = summary
            print(f"{name:14s} {label:38s} position RMSE {summary['position_rmse_m'] * 100:7.3f} cm", flush=True)
    return runs


def plant_table(runs: dict) -> str:
    header = (
        "| scenario, SE(3) + observers | plant | position RMSE (cm) | max position error (cm) | attitude error RMSE (deg) "
        "| force observer RMSE (m/s^2) | torque observer RMSE (rad/s^2) | peak rotor thrust (N) | time saturated (%) |"
    )
    lines = [header, "|" + "---|" * 9]
    for name, by_label in runs.items():
        for label, s in by_label.items():
            lines.append(
                f"| {name}, SE(3) + observers | {label} | {_cell(s, 'position_rmse_m', 100)} "
                f"| {_cell(s, 'position_max_error_m', 100)} | {_cell(s, 'attitude_error_rmse_deg')} "
                f"| {_cell(s, 'force_observer_rmse_m_s2')} | {_cell(s, 'torque_observer_rmse_rad_s2')} "
                f"| {_cell(s, 'peak_rotor_thrust_N')} | {_cell(s, 'rotor_saturation_fraction', 100, '{:.1f}')} |"
            )
    return "\n".join(lines)


def run_all(duration: float | None = None, names=SCENARIOS, configurations=CONFIGURATIONS) -> dict:
    """{scenario: {label: (SimResult, summary)}}; ``duration`` shortens every run (for tests)."""
    runs: dict = {}
    for name in names:
        runs[name] = {}
        for controller, compensation, label in configurations:
            scenario = scenarios.get(name).replace(controller=controller, compensation=compensation)
            if duration is not None:
                scenario = scenario.replace(duration=min(duration, scenario.duration))
            result = Simulator(scenario).run()
            runs[name][label] = (result, summarize(result))
            print(f"{name:14s} {label:38s} {result.status.value:9s} position RMSE {runs[name][label][1]['position_rmse_m'] * 100:7.3f} cm", flush=True)
    return runs


def _cell(summary: dict, key: str, scale: float = 1.0, form: str = "{:.3g}") -> str:
    value = summary.get(key)
    if value is None:
        return "-"
    if isinstance(value, list):
        return " / ".join(form.format(v * scale) for v in value)
    return form.format(value * scale)


def table(runs: dict) -> str:
    header = (
        "| scenario | configuration | position RMSE (cm) | max position error (cm) | attitude error RMSE (deg) "
        "| joint RMSE (deg) | force observer RMSE (m/s^2) | torque observer RMSE (rad/s^2) | peak rotor thrust (N) "
        "| time saturated (%) |"
    )
    lines = [header, "|" + "---|" * 10]
    for name, by_label in runs.items():
        for label, (_, s) in by_label.items():
            lines.append(
                f"| {name} | {label} | {_cell(s, 'position_rmse_m', 100)} | {_cell(s, 'position_max_error_m', 100)} "
                f"| {_cell(s, 'attitude_error_rmse_deg')} | {_cell(s, 'joint_rmse_deg')} "
                f"| {_cell(s, 'force_observer_rmse_m_s2')} | {_cell(s, 'torque_observer_rmse_rad_s2')} "
                f"| {_cell(s, 'peak_rotor_thrust_N')} | {_cell(s, 'rotor_saturation_fraction', 100, '{:.1f}')} |"
            )
    return "\n".join(lines)


def write_report(runs: dict, doc: Path, images: Path, wall: float, plant_runs: dict | None = None,
                 world_runs: dict | None = None) -> list[Path]:
    from aerialmanip.plots import fig_position_error_comparison

    images.mkdir(parents=True, exist_ok=True)
    written = []
    figure_lines = []
    for name, by_label in runs.items():
        figure = fig_position_error_comparison({label: result for label, (result, _) in by_label.items()}, title=name)
        path = images / f"results_{name}.png"
        figure.savefig(path, dpi=100)
        written.append(path)
        figure_lines.append(f"### {name}\n\n![{name}: position error by configuration]({_relative(path, doc.parent)})\n")
    arm_sweep = runs.get("arm-sweep", {})
    goal = ""
    if arm_sweep:
        observer = arm_sweep["SE(3) + observers"][1]["position_rmse_m"] * 100
        none = arm_sweep["SE(3), no compensation"][1]["position_rmse_m"] * 100
        goal = (
            f"**arm-sweep goal** (position RMSE at most 1 cm with observer compensation, clearly below SE(3) without): "
            f"{observer:.2f} cm with the observers against {none:.2f} cm without, "
            f"{'met' if observer <= 1.0 and observer < none / 2 else 'NOT met'}. For scale, a published C++ simulator "
            "of a quadrotor with a heavier 2-DoF arm reports 8.7 cm (PID) and 3.4 cm (SDRE) for its arm sweep.\n"
        )
    doc.write_text(
        "# Results: what the observers buy\n\n"
        f"Regenerate with `python examples/ablation.py` (aerialmanip {__version__}; this run took {wall:.0f} s).\n"
        "Every run is the coupled Pinocchio model with rotor limits and the default gains; the thesis controller "
        "regulates z only (its §4.1), SE(3) all of position and heading. Observer errors are after each scenario's "
        "transient; attitude error is the angle to the controller's attitude reference (SE(3): R_d; thesis: the "
        "start turned by w_ref). Under SE(3), thesis-4.2's angular-velocity reference is not used: SE(3) holds "
        "the position instead of rotating. The model feed-forward is an oracle (the arm's true reaction from RNEA), "
        "shown to bound what compensation can achieve.\n\n"
        + goal + "\n" + table(runs) + "\n\n" + _plant_section(plant_runs) + _world_section(world_runs)
        + SENSING_SECTION
        + "## Position error over time\n\n" + "\n".join(figure_lines)
    )
    written.append(doc)
    return written


def world_table(runs: dict) -> str:
    header = ("| scenario | configuration | position RMSE (cm) | landing impact (N) | push force RMSE (N) "
              "| push estimate RMSE (N) | placement error (mm) | placed at (s) | force observer RMSE, arm + contact (m/s^2) |")
    lines = [header, "|" + "---|" * 9]
    for name, by_label in runs.items():
        for label, (_, s) in by_label.items():
            placement = next(iter((s.get("placements") or {}).values()), {})
            lines.append(
                f"| {name} | {label} | {_cell(s, 'position_rmse_m', 100)} | {_cell(s, 'landing_impact_force_N')} "
                f"| {_cell(s, 'push_force_rmse_N')} | {_cell(s, 'push_force_estimate_rmse_N')} "
                f"| {_cell(placement, 'placement_error_m', 1000)} | {_cell(placement, 'placed_at_s')} "
                f"| {_cell(s, 'force_observer_rmse_with_contact_m_s2')} |")
    return "\n".join(lines)


def _world_section(world_runs: dict | None) -> str:
    if not world_runs:
        return ""
    return (
        "## In a world: landing, pushing, placing\n\n"
        "The world scenarios (docs/world.md) with frictional contact: the vehicle standing on its feet, the "
        "tool tip on a wall, a box gripped and set on a shelf. Landing impact is the peak support force once the "
        "vehicle has flown; the push force is the true contact force along the wall's normal against the "
        "2 N command once ramped in, and the observer's estimate against it; placement is the box's final "
        "distance from its place on the shelf, and the time from which it stays within 1 cm of it. The force "
        "observer's error is against the whole disturbance on the base: the arm's reaction plus the contact "
        "force. The model feed-forward knows the arm's reaction, not the contact.\n\n" + world_table(world_runs) + "\n\n"
    )


def _plant_section(plant_runs: dict | None) -> str:
    if not plant_runs:
        return ""
    return (
        "## What motor lag and drag cost\n\n"
        "The stack assumes ideal rotors and still air; here the plant has first-order motors (thrust from rotor "
        "speed, which follows its command with the time constants shown: up / down) or linear body drag, or both "
        "(`[plant]` in a scenario, docs/scenarios.md). The observers see both as disturbance: their errors "
        "against the arm's reaction grow by what they absorb.\n\n" + plant_table(plant_runs) + "\n\n"
    )


def _relative(path: Path, base: Path) -> str:
    try:
        return str(path.resolve().relative_to(base.resolve()))
    except ValueError:
        return str(path)


SENSING_SECTION = (
    "## Flying on sensors\n\n"
    "The rows above read the plant's exact state. The same SE(3) + observers runs of arm-sweep and thesis-4.1 "
    "flown on mocap-class and GNSS-class sensors through the state estimator (position RMSE, F_hat and T_hat "
    "error against the logged truth, estimator errors and NEES) are in [sensing-results.md](sensing-results.md), "
    "generated by `python examples/sensing_results.py` (about 4 minutes, so not part of this script); why the "
    "observers degrade there, mostly through encoder quantization, and what recovers them: "
    "[sensing.md](sensing.md).\n\n"
)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--doc", type=Path, default=ROOT / "docs" / "results.md", help="the report to write")
    parser.add_argument("--images", type=Path, default=ROOT / "docs" / "images", help="folder for the figures")
    parser.add_argument("--duration", type=float, help="shorten every run to at most this many seconds (quick check)")
    parser.add_argument("--scenarios", nargs="+", default=list(SCENARIOS + WORLD_SCENARIOS),
                        choices=SCENARIOS + WORLD_SCENARIOS, metavar="NAME")
    args = parser.parse_args(argv)
    started = time.perf_counter()
    runs = run_all(args.duration, [name for name in args.scenarios if name in SCENARIOS])
    plant_runs = run_plant_effects(args.duration, [name for name in PLANT_SCENARIOS if name in args.scenarios])
    world_runs = run_all(args.duration, [name for name in args.scenarios if name in WORLD_SCENARIOS], WORLD_CONFIGURATIONS)
    for path in write_report(runs, args.doc, args.images, time.perf_counter() - started, plant_runs, world_runs):
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
