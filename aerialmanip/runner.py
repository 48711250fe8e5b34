"""Run a scenario and write what a user asked for: ``result.npz``, ``summary.json``, figures.

What the command line's ``simulate`` does, as functions a script can call too.  A run
that diverges or is interrupted still writes everything it computed.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
from dataclasses import dataclass
from pathlib import Path

from .errors import ConfigError
from .stack import registry
from .sim.result import SimResult
from .sim.scenario import Scenario, SimConfig

SCENARIO_FILE_SUFFIXES = (".toml", ".yaml", ".yml", ".json")


@dataclass
class Outcome:
    """A finished (or stopped) run: its result, its summary and the files written."""

    result: SimResult
    summary: dict
    files: list[Path]
    interrupted: str | None = None  # what Ctrl-C stopped after the data was saved (e.g. the figures)


def is_file_argument(text: str | os.PathLike) -> bool:
    """Whether a scenario or gains argument names a file (a suffix or a folder), not a built-in."""
    text = os.fspath(text)
    return text.endswith(SCENARIO_FILE_SUFFIXES) or os.sep in text


def load_scenario(source: str | os.PathLike, literal: bool = False) -> Scenario:
    """A built-in scenario by name, or a scenario file (.toml, .yaml, .json)."""
    from . import scenarios

    text = os.fspath(source)
    if is_file_argument(text):
        from .scenarios.files import load_scenario_file

        if literal:
            raise ConfigError("--literal applies to the thesis's built-in scenarios, not to scenario files")
        return load_scenario_file(text)
    return scenarios.get(text, literal=literal)


def scenario_from_arguments(
    source, literal=False, dt=None, duration=None, gains=None, integrator=None, controller=None, compensation=None, robot=None,
    sensing=None,
) -> Scenario:
    """A scenario with the command line's overrides applied (each checked, one-line errors)."""
    scenario = load_scenario(source, literal=literal)
    changes: dict = {
        key: value for key, value in (("controller", controller), ("compensation", compensation), ("robot", robot)) if value is not None
    }
    if duration is not None:
        changes["duration"] = duration
    if gains is not None:
        changes["gains"] = gains_from_argument(gains)
    if sensing is not None:
        from .sensing.params import sensing_choice

        changes["sensing"] = sensing_choice(scenario.sensing, sensing)
    sim = scenario.sim
    if dt is not None:
        sim = with_physics_step(sim, dt)
    if integrator is not None:
        sim = dataclasses.replace(sim, integrator=integrator)
    return scenario.replace(sim=sim, **changes)


def gains_from_argument(gains: str):
    """``--gains``: a gain-set name, or a TOML/YAML/JSON file holding a gains table
    (at its top level or under ``[gains]``; see :mod:`aerialmanip.stack.gains`)."""
    if not is_file_argument(gains):
        return registry.check("gain set", registry.GAIN_SETS, gains)
    from .scenarios.files import read_table_file
    from .stack.gains import check_gains

    data = read_table_file(gains)
    table = data["gains"] if isinstance(data.get("gains"), dict) and len(data) == 1 else data
    try:
        return check_gains(table)
    except ConfigError as error:
        raise ConfigError(f"{gains}: {error}") from None


def with_physics_step(sim: SimConfig, dt: float) -> SimConfig:
    """``sim`` with physics step ``dt``; control, joint-control and log periods become the
    nearest whole multiples of it (at least one step)."""
    if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
        raise ConfigError(f"--dt must be a positive number of seconds, got {dt!r}")

    def multiple(period: float) -> float:
        return max(1, round(period / dt)) * dt

    control_dt = multiple(sim.control_dt)
    joint_dt = multiple(min(sim.joint_control_dt, control_dt))
    if round(control_dt / dt) % round(joint_dt / dt):
        joint_dt = dt  # it must divide the control period
    return dataclasses.replace(sim, dt=dt, control_dt=control_dt, joint_control_dt=joint_dt, log_dt=multiple(sim.log_dt))


def output_files(plots: bool, html: bool, mcap: bool = False) -> tuple[str, ...]:
    """What :func:`run_scenario` writes into its output folder (names and glob patterns)."""
    return (("result.npz", "summary.json") + (("fig_*.png",) if plots else ()) + (("flight.html",) if html else ())
            + (("flight.mcap",) if mcap else ()))


def run_scenario(
    scenario: Scenario, out_dir: str | os.PathLike, plots: bool = True, html: bool = False, progress=None, robot=None,
    mcap: bool = False,
) -> Outcome:
    """Simulate ``scenario``; write ``result.npz``, ``summary.json``, unless ``plots`` is
    False ``fig_*.png``, with ``html`` a self-contained ``flight.html`` and with ``mcap``
    ``flight.mcap`` (ROS 2 messages, docs/export.md) into ``out_dir``."""
    from .inputs import check_out_dir, check_run_size
    from .sim.scenario import check_events
    from .sim.simulator import Simulator
    from .sim.summary import summarize

    out = Path(out_dir)
    check_out_dir(out, output_files(plots, html, mcap))  # before the run: a long run must not be lost to a bad --out
    if mcap:
        from .export.mcap_file import require_mcap

        require_mcap()  # likewise, to a missing optional package
    simulator = Simulator(scenario, robot=robot)
    check_run_size(scenario, simulator.robot)
    check_events(scenario, simulator.robot)
    result = simulator.run(progress=progress)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise ConfigError(f"--out {out}: cannot create it: {error.strerror}") from None
    summary = summarize(result)
    from .sensing.report import estimator_summary  # {} when the stack read the truth

    summary.update(estimator_summary(result.channels, scenario.transient))
    files = [result.save(out / "result.npz"), _write_json(out / "summary.json", summary)]
    if mcap:
        from .export import write_mcap

        files.append(write_mcap(result, out / "flight.mcap", robot=simulator.robot, summary=summary))
    try:
        if plots:
            from .plots import save_all

            files += save_all(result, out, robot=simulator.robot)
        if html:
            from .viz import write_flight_html

            files.append(write_flight_html(result, simulator.robot, out / "flight.html"))
    except KeyboardInterrupt:  # the data is saved; the figures are what was stopped
        return Outcome(result=result, summary=summary, files=files, interrupted="while the figures were drawn")
    return Outcome(result=result, summary=summary, files=files)


def _write_json(path: Path, data: dict) -> Path:
    path.write_text(json.dumps(data, indent=2, allow_nan=True) + "\n")
    return path
