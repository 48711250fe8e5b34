"""The ``aerialmanip`` command line.

Bad input (a missing file, a defective URDF, an invalid option value) is reported as
one line on stderr with exit code 2, never a traceback.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np
import pinocchio as pin  # already loaded by the package; named here for --version

from . import __version__
from .errors import AerialManipError

EXIT_BAD_INPUT = 2


def main(argv: list[str] | None = None) -> int:
    from . import cache

    code = _command(argv)
    notices = cache.take_notices()  # after the command: a one-line error stays one line
    if code != EXIT_BAD_INPUT:
        for line in notices:
            print(line, file=sys.stderr)
    return code


def _command(argv: list[str] | None) -> int:
    from .inputs import one_line
    from .cli_input import UsageError, closed_stdout, command_names, one_line_parser, sigterm_as_interrupt

    parser = one_line_parser(_parser())
    try:
        args = parser.parse_args(argv)
    except UsageError as error:
        print(error, file=sys.stderr)
        return EXIT_BAD_INPUT
    if not hasattr(args, "run"):  # one line, like every other usage error
        print(f"aerialmanip: error: a command is needed: one of {', '.join(command_names(parser))} "
              "(see aerialmanip --help)", file=sys.stderr)
        return EXIT_BAD_INPUT
    try:
        with sigterm_as_interrupt():
            return args.run(args) or 0
    except AerialManipError as error:
        print(f"aerialmanip {args.command}: error: {one_line(error)}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print(f"aerialmanip {args.command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # `aerialmanip ... | head`: the reader left; nothing to say
        closed_stdout()
        return 0


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="aerialmanip",
        description="Model, control, simulate and teleoperate aerial manipulators (Pinocchio).",
    )
    parser.add_argument("--version", action="version", version=f"aerialmanip {__version__} (Pinocchio {pin.__version__})")
    commands = parser.add_subparsers(dest="command", metavar="COMMAND")

    info = commands.add_parser("info", help="describe a robot: DoF, joints, frames, masses, inertias, limits")
    info.add_argument("source", nargs="?", default=None, help="URDF file or example-robot-data name (default: the shipped vehicle)")
    info.add_argument("--json", action="store_true", help="print one JSON object")
    info.set_defaults(run=_run_info)

    check = commands.add_parser("check", help="validate a URDF file: prints OK or what is wrong")
    check.add_argument("urdf", help="URDF file (or example-robot-data name)")
    check.set_defaults(run=_run_check)

    scenarios = commands.add_parser("scenarios", help="list the built-in scenarios")
    scenarios.set_defaults(run=_run_scenarios)

    simulate = commands.add_parser(
        "simulate",
        help="run a scenario on the coupled model; write result.npz, summary.json and figures",
        description="Run a scenario (a built-in name or a scenario file) on the coupled Pinocchio model. "
        "Writes DIR/result.npz, DIR/summary.json and DIR/fig_*.png. Exit code 0 when the run completes, "
        "1 when it diverges or is interrupted (what was computed is saved), 2 on bad input.",
    )
    simulate.add_argument("scenario", help="scenario name (see 'aerialmanip scenarios') or a .toml/.yaml file")
    simulate.add_argument("--out", metavar="DIR", help="output folder (default: results/<scenario>[-literal])")
    simulate.add_argument("--dt", type=float, metavar="DT", help="physics step, s (control and log periods are kept as multiples of it)")
    simulate.add_argument("--duration", type=float, metavar="S", help="simulated time, s")
    simulate.add_argument("--literal", action="store_true", help="the thesis's literal form: step references, unlimited actuators, Table 4.1 gains")
    _add_stack_options(simulate)
    simulate.add_argument("--robot", metavar="SOURCE", help="fly another robot: a URDF file or an example-robot-data name (e.g. borinot)")
    simulate.add_argument("--integrator", choices=("rk4", "euler"), help="integrator (default: the scenario's)")
    simulate.add_argument("--sensing", choices=("truth", "sensors", "mocap", "gnss"),
                          help="what the stack reads: the plant's state (truth, default), or sensors + estimator (docs/sensing.md)")
    simulate.add_argument("--no-plots", action="store_true", help="skip the figures")
    simulate.add_argument("--html", action="store_true", help="also write DIR/flight.html, a self-contained 3D playback")
    simulate.add_argument("--mcap", action="store_true", help="also write DIR/flight.mcap, ROS 2 messages for Foxglove and PlotJuggler (docs/export.md)")
    simulate.add_argument("--quiet", action="store_true", help="no progress line")
    simulate.set_defaults(run=_run_simulate)

    play = commands.add_parser(
        "play",
        help="replay a result in the browser (MeshCat on 127.0.0.1) or export it as one HTML file",
        description="Replay RESULT.npz in MeshCat: without --html, serve it on 127.0.0.1, print the URL and play "
        "until Ctrl-C; with --html, write one self-contained HTML file that plays offline.",
    )
    play.add_argument("result", help="a result.npz written by 'aerialmanip simulate'")
    play.add_argument("--speed", type=float, default=1.0, metavar="X", help="playback speed factor (default 1)")
    play.add_argument("--html", metavar="FILE", help="write a self-contained HTML animation instead of serving")
    play.add_argument("--port", type=int, metavar="N", help="web port of the live viewer (default: the first free from 7000)")
    play.set_defaults(run=_run_play)

    export = commands.add_parser(
        "export",
        help="write a result as an MCAP file of ROS 2 messages (Foxglove, PlotJuggler, ros2 bag)",
        description="Write RESULT.npz as OUT.mcap: /tf, /joint_states, /odom, /reference/pose, /arm_reaction/*, "
        "/rotors/thrust (and /imu, /fix with sensors) as ROS 2 messages, the URDF, scenario and summary (docs/export.md).",
    )
    export.add_argument("result", help="a result.npz written by 'aerialmanip simulate' or recorded by 'aerialmanip teleop'")
    export.add_argument("--mcap", metavar="OUT.mcap", required=True, help="the MCAP file to write")
    export.add_argument("--robot", metavar="SOURCE", help="the robot that flew it, when the one its meta names is not found")
    export.set_defaults(run=_run_export)

    from .console.command import add_teleop_parser  # the live session's command lives in its own module
    add_teleop_parser(commands).add_argument(
        "--mcap", action="store_true", help="also write RECORD/flight.mcap when the session ends (docs/export.md)")
    from .sweep.command import add_parser as add_sweep_parser
    add_sweep_parser(commands)
    return parser


def _add_stack_options(parser: argparse.ArgumentParser) -> None:
    """--gains, --controller, --compensation: the choices of the stack registry."""
    from .stack import registry

    parser.add_argument("--gains", metavar="NAME|FILE", help=f"gain set: {registry.help_text(registry.GAIN_SETS)}; or a .toml/.yaml/.json gains table (a set plus overrides, docs/scenarios.md)")
    parser.add_argument("--controller", choices=registry.names(registry.CONTROLLERS), help=registry.help_text(registry.CONTROLLERS))
    parser.add_argument("--compensation", choices=registry.names(registry.COMPENSATIONS),
                        help="what the controllers get for the arm's reaction: " + registry.help_text(registry.COMPENSATIONS))


def _run_scenarios(args) -> int:
    from . import scenarios

    for name, description in scenarios.describe():
        print(f"{name:14s} {description}")
    return 0


def _run_simulate(args) -> int:
    from pathlib import Path

    from .cli_input import naming_the_input
    from .runner import run_scenario, scenario_from_arguments

    scenario = scenario_from_arguments(
        args.scenario, literal=args.literal, dt=args.dt, duration=args.duration, gains=args.gains, integrator=args.integrator,
        controller=args.controller, compensation=args.compensation, robot=args.robot, sensing=args.sensing,
    )
    from .inputs import safe_name

    out = Path(args.out) if args.out else Path("results") / safe_name(scenario.name + ("-literal" if scenario.literal else ""))
    progress = None if args.quiet else _ProgressLine(scenario.name)
    with naming_the_input(args.scenario, args.gains):  # errors found once the robot is loaded
        outcome = run_scenario(scenario, out, plots=not args.no_plots, html=args.html, progress=progress, mcap=args.mcap)
    if progress is not None:
        progress.close()
    print(format_summary(outcome.summary))
    for path in outcome.files:
        print(f"wrote {path}")
    if outcome.interrupted:
        print(f"aerialmanip simulate: interrupted {outcome.interrupted}; result.npz and summary.json are saved in {out}",
              file=sys.stderr)
        return 1
    if outcome.result.status.value != "completed":
        print(f"aerialmanip simulate: {outcome.result.message}; what was computed is saved in {out}", file=sys.stderr)
        return 1
    return 0


class _ProgressLine:
    """A one-line progress report on stderr (updated in place on a terminal)."""

    def __init__(self, name: str):
        self.name, self.started, self.last = name, time.perf_counter(), -1
        self.tty = sys.stderr.isatty()

    def __call__(self, t: float, duration: float) -> None:
        percent = int(100 * t / duration)
        if percent == self.last or (not self.tty and percent % 10):
            return
        self.last = percent
        elapsed = time.perf_counter() - self.started
        eta = elapsed * (duration - t) / t if t > 0 else float("nan")
        line = f"{self.name}: t = {t:6.2f} / {duration:g} s  {percent:3d}%  elapsed {elapsed:5.1f} s  eta {eta:5.1f} s"
        print(("\r" + line) if self.tty else line, end="" if self.tty else "\n", file=sys.stderr, flush=True)

    def close(self) -> None:
        if self.tty and self.last >= 0:
            print(file=sys.stderr)


SUMMARY_ROWS = (
    ("status", "status", "{}"),
    ("position_rmse_controlled_axes_m", "position RMSE, controlled axes", "{:.4g} m"),
    ("position_final_error_controlled_axes_m", "final position error, controlled axes", "{:.4g} m"),
    ("position_rmse_m", "position RMSE, 3D", "{:.4g} m"),
    ("joint_rmse_deg", "joint RMSE", "{} deg"),
    ("joint_max_error_deg", "joint max error", "{} deg"),
    ("angular_velocity_rmse_rad_s", "angular-velocity RMSE after transient", "{:.4g} rad/s"),
    ("max_tilt_deg", "max tilt", "{:.4g} deg"),
    ("force_observer_rmse_m_s2", "force observer RMSE after transient", "{:.4g} m/s^2"),
    ("torque_observer_rmse_rad_s2", "torque observer RMSE after transient", "{:.4g} rad/s^2"),
    ("estimator_position_rmse_m", "estimator position RMSE (sensors)", "{:.4g} m"),
    ("estimator_attitude_rmse_deg", "estimator attitude RMSE (sensors)", "{:.4g} deg"),
    ("peak_thrust_N", "peak thrust", "{:.4g} N"),
    ("peak_rotor_thrust_N", "peak rotor thrust", "{:.4g} N"),
    ("rotor_saturation_fraction", "time with a rotor saturated", "{:.1%}"),
    ("arm_saturation_fraction", "time with a joint at its effort limit", "{:.1%}"),
    ("force_observer_rmse_with_contact_m_s2", "force observer RMSE, arm + contact", "{:.4g} m/s^2"),
    ("contact_force_peak_N", "peak contact force on the robot", "{:.4g} N"),
    ("landing_impact_force_N", "landing impact (peak support)", "{:.4g} N"),
    ("landed_final", "landed at the end", "{}"),
    ("push_force_rmse_N", "push force RMSE (true vs commanded)", "{:.4g} N"),
    ("push_force_estimate_rmse_N", "push force estimate RMSE (vs true)", "{:.4g} N"),
    ("wall_time_s", "wall time", "{:.2f} s"),
    ("steps_per_second", "physics steps per second", "{:,.0f}"),
    ("real_time_factor", "real-time factor (simulated / wall)", "{:.3g}"),
)


def format_summary(summary: dict) -> str:
    """The summary as a two-column table."""
    lines = [f"{summary.get('scenario')}: {summary.get('message')}"]
    for key, label, form in SUMMARY_ROWS:
        if summary.get(key) is None:
            continue
        value = summary[key]
        if isinstance(value, list):
            value = ", ".join(f"{x:.3g}" for x in value)
        lines.append(f"  {label:40s} {form.format(value)}")
    for name, placement in (summary.get("placements") or {}).items():
        placed = placement["placed_at_s"]
        when = f", placed at {placed:.2f} s" if placed is not None else ", not placed"
        lines.append(f"  {'placement error, ' + name:40s} {placement['placement_error_m']:.3g} m{when}")
    return "\n".join(lines)


def _run_play(args) -> int:
    from .viz import play_main

    return play_main(args.result, speed=args.speed, html=args.html, port=args.port)


def _run_export(args) -> int:
    from .export.mcap_file import export_result

    path = export_result(args.result, args.mcap, robot=args.robot)
    print(f"wrote {path}")
    return 0


def _run_check(args) -> int:
    from .robot import load

    robot = load(args.urdf)
    print(f"OK {robot.urdf_path}: nq={robot.nq} nv={robot.nv}, {len(robot.arm_joint_names)} arm joints, "
          f"{len(robot.rotors)} rotors, {robot.total_mass:.4g} kg")
    return 0


def _run_info(args) -> int:
    from .robot import load

    robot = load(args.source)
    description = describe(robot)
    if args.json:
        print(json.dumps(description, indent=2))
    else:
        print(_format_description(description))
    return 0


def describe(robot) -> dict:
    """A JSON-ready description of a robot (what ``aerialmanip info --json`` prints)."""
    q0 = robot.neutral()
    com_W = robot.center_of_mass(q0)
    return {
        "name": robot.name,
        "urdf": str(robot.urdf_path),
        "nq": robot.nq,
        "nv": robot.nv,
        "base_link": robot.base_link,
        "base_mass": robot.base_mass,
        "arm_mass": robot.arm_mass,
        "total_mass": robot.total_mass,
        "base_com_B": robot.base_com_B.tolist(),
        "base_inertia_B": robot.base_inertia_B.tolist(),
        "com_at_neutral_B": com_W.tolist(),
        "arm_joints": [_joint_entry(robot, i, name) for i, name in enumerate(robot.arm_joint_names)],
        "end_effector_frame": robot.ee_frame_name,
        "frames": [frame.name for frame in robot.model.frames if frame.name != "universe"],
        "rotors": [_rotor_entry(rotor) for rotor in robot.rotors],
        "drag_B": None if robot.drag_B is None else list(robot.drag_B),
    }


def _joint_entry(robot, index: int, name: str) -> dict:
    joint_id = robot.model.getJointId(name)
    inertia = robot.model.inertias[joint_id]
    return {
        "name": name,
        "lower": float(robot.q_arm_lower[index]),
        "upper": float(robot.q_arm_upper[index]),
        "effort": float(robot.arm_effort_limit[index]),
        "velocity": float(robot.arm_velocity_limit[index]),
        "link_mass": float(inertia.mass),
        "link_com": np.asarray(inertia.lever).tolist(),
        "link_inertia_com": np.asarray(inertia.inertia).tolist(),
    }


def _rotor_entry(rotor) -> dict:
    return {
        "name": rotor.name,
        "p_B": rotor.p_B.tolist(),
        "axis_B": rotor.axis_B.tolist(),
        "spin": "ccw" if rotor.spin > 0 else "cw",
        "max_thrust": rotor.max_thrust,
        "moment_coefficient": rotor.moment_coefficient,
        "time_constant_up": rotor.time_constant_up,
        "time_constant_down": rotor.time_constant_down or rotor.time_constant_up,
    }


def _format_description(d: dict) -> str:
    lines = [
        f"{d['name']}  ({d['urdf']})",
        f"  degrees of freedom: nq = {d['nq']}, nv = {d['nv']} (free-flyer base + {len(d['arm_joints'])} arm joints)",
        f"  mass: base {d['base_mass']:.4g} kg, arm {d['arm_mass']:.4g} kg, total {d['total_mass']:.4g} kg",
        f"  base link '{d['base_link']}': CoM {_vec(d['base_com_B'])} m, inertia diag {_vec(np.diag(d['base_inertia_B']))} kg m^2",
        f"  whole-system CoM at the neutral configuration: {_vec(d['com_at_neutral_B'])} m (B)",
        f"  end effector frame: {d['end_effector_frame']}",
    ]
    for joint in d["arm_joints"]:
        lines.append(
            f"  joint {joint['name']}: [{joint['lower']:.4g}, {joint['upper']:.4g}] rad, "
            f"effort {joint['effort']:.4g} N m, velocity {joint['velocity']:.4g} rad/s, "
            f"link {joint['link_mass']:.4g} kg, CoM {_vec(joint['link_com'])} m"
        )
    for rotor in d["rotors"]:
        lines.append(
            f"  rotor {rotor['name']}: at {_vec(rotor['p_B'])} m, {rotor['spin']}, "
            f"max thrust {rotor['max_thrust']:.4g} N, moment coefficient {rotor['moment_coefficient']:.4g} m"
            + ("" if rotor["time_constant_up"] is None else
               f", motor lag {rotor['time_constant_up']:.4g} s up / {rotor['time_constant_down']:.4g} s down")
        )
    if not d["rotors"]:
        lines.append("  rotors: none declared in the URDF")
    if d["drag_B"] is not None:
        lines.append(f"  linear body drag: {_vec(d['drag_B'])} N s/m (B)")
    lines.append(f"  frames: {', '.join(d['frames'])}")
    return "\n".join(lines)


def _vec(values) -> str:
    return "(" + ", ".join(f"{float(x):.4g}" for x in values) + ")"


if __name__ == "__main__":
    sys.exit(main())
