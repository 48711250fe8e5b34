"""Sweeps: specs, the batch engine against a Simulator per vehicle, export, divergence, the CLI."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from aerialmanip.cli import main
from aerialmanip.errors import ConfigError
from aerialmanip.sweep import load_spec, make_vehicles, run_vehicles
from aerialmanip.sweep.rows import row_from_summary, rows_equal
from aerialmanip.sweep.spec import Parameter, SweepSpec

# Every kind of parameter a spec varies, on arm-sweep (SE(3) + observers), short runs.
MIXED = """
name = "mixed"
scenario = "arm-sweep"
vehicles = 4
seed = 3
duration = 0.4

[base]
events = [{type = "payload", time = 0.2, mass = 0.1}, {type = "gust", start = 0.1, end = 0.3, force_W = [0.0, 0.0, 0.0]}]

[[parameters]]
path = "events[0].mass"
distribution = "uniform"
low = 0.05
high = 0.3

[[parameters]]
path = "events[0].time"
values = [0.15, 0.25]

[[parameters]]
path = "events[1].force_W[0]"
distribution = "normal"
mean = 0.0
std = 3.0

[[parameters]]
path = "gains.se3.k_x[0]"
distribution = "uniform"
low = 15.0
high = 30.0

[[parameters]]
path = "initial.p_WB[1]"
values = [-0.05, 0.05]
"""

RTOL, ATOL = 1e-9, 1e-12  # atol: metrics that are zero up to rounding (1e-17 m on an unexcited axis)


@pytest.fixture
def mixed(tmp_path):
    path = tmp_path / "mixed.toml"
    path.write_text(MIXED)
    return load_spec(str(path))


def test_random_draws_are_seeded_per_vehicle_and_grids_cycle(mixed):
    first = mixed.values(2)
    assert mixed.replace(vehicles=100).values(2) == first  # vehicle k does not depend on N
    assert mixed.replace(seed=4).values(2)["events[0].mass"] != first["events[0].mass"]
    grid = [(mixed.values(k)["events[0].time"], mixed.values(k)["initial.p_WB[1]"]) for k in range(4)]
    assert grid == [(0.15, -0.05), (0.15, 0.05), (0.25, -0.05), (0.25, 0.05)]
    vehicles = make_vehicles(mixed)
    assert vehicles[1].scenario["events"][0]["mass"] == mixed.values(1)["events[0].mass"]
    assert vehicles[1].scenario["gains"]["se3"]["k_x"][0] == mixed.values(1)["gains.se3.k_x[0]"]
    assert vehicles[1].scenario["gains"]["se3"]["k_x"][1] == pytest.approx(22.5)  # the others as in the set


@pytest.mark.parametrize("integrator", ["rk4", "euler"])
def test_batch_engine_reproduces_a_simulator_per_vehicle(mixed, integrator):
    spec = mixed.replace(base=dict(mixed.base, sim={"integrator": integrator}))
    vehicles = make_vehicles(spec)
    serial = run_vehicles(vehicles, engine="serial")
    batch = run_vehicles(vehicles, engine="batch")
    assert [row["status"] for row in serial] == ["completed"] * 4
    assert rows_equal(serial, batch, RTOL, ATOL) is None
    # the vehicles differ: the parameters reach the plant and the stack
    assert len({row["position_rmse_m"] for row in batch}) == 4
    assert all(row["events[0].mass"] == vehicle.values["events[0].mass"] for row, vehicle in zip(batch, vehicles))


def test_two_threads_give_the_same_rows(mixed, monkeypatch):
    from aerialmanip.sim import lanes

    monkeypatch.setattr(lanes, "MIN_COLUMNS_PER_THREAD", 1)  # two lanes per group: both threads work
    spec = mixed.replace(vehicles=2, duration=0.1, base={}, parameters=mixed.parameters[3:])
    vehicles = make_vehicles(spec)
    assert rows_equal(run_vehicles(vehicles, engine="serial"), run_vehicles(vehicles, threads=2), RTOL, ATOL) is None


def test_a_diverging_vehicle_is_marked_and_the_others_go_on():
    spec = SweepSpec(name="spin", scenario="arm-sweep", duration=0.1,
                     parameters=(Parameter("initial.w_B[0]", values=(0.0, 2000.0, 1.0)),))
    vehicles = make_vehicles(spec)
    for engine in ("serial", "batch"):
        rows = run_vehicles(vehicles, engine=engine)
        assert [row["status"] for row in rows] == ["completed", "diverged", "completed"], engine
        assert "angular rate" in rows[1]["message"] and "exceeds" in rows[1]["message"]
    assert rows_equal(run_vehicles(vehicles, engine="serial"), rows, RTOL, ATOL) is None


def _csv_rows(path):
    with open(path) as handle:
        return {int(row["vehicle"]): row for row in csv.DictReader(handle)}


def test_exported_vehicles_rerun_alone_equal_the_sweep(tmp_path, capsys):
    spec_file = tmp_path / "robot.toml"
    spec_file.write_text(MIXED.replace('name = "mixed"', 'name = "robot"') + """
[[parameters]]
path = "robot.link_2.mass"
distribution = "uniform"
low = 0.08
high = 0.15
""")
    out = tmp_path / "out"
    assert main(["sweep", str(spec_file), "--out", str(out), "--no-plots", "--quiet"]) == 0
    record = json.loads((out / "sweep.json").read_text())
    assert record["vehicles"] == 4 and record["status_counts"] == {"completed": 4}
    assert record["vehicle_steps"] == 4 * 800 and record["vehicle_steps_per_second"] > 0
    swept = _csv_rows(out / "sweep.csv")
    for k in (0, 3):  # a sample of the vehicles
        assert main(["sweep", str(spec_file), "--out", str(out), "--export", str(k)]) == 0
        alone = tmp_path / f"alone{k}"
        assert main(["simulate", str(out / f"vehicle_{k}.json"), "--out", str(alone), "--no-plots", "--quiet"]) == 0
        summary = json.loads((alone / "summary.json").read_text())
        exported = json.loads((out / f"vehicle_{k}.json").read_text())
        assert exported["robot"].endswith(".urdf")  # the changed robot travels as its own URDF
        row = row_from_summary(make_vehicles(load_spec(str(spec_file)), indices=[k])[0], summary)
        for key, value in row.items():
            if isinstance(value, float):
                assert abs(float(swept[k][key]) - value) <= max(RTOL * abs(value), ATOL), (k, key)
            else:
                assert swept[k][key] == str(value), (k, key)
    capsys.readouterr()


def test_sweep_writes_figures_of_each_varied_parameter(tmp_path, mixed):
    from aerialmanip.sweep.command import run_sweep

    spec = mixed.replace(vehicles=3, duration=0.3, parameters=mixed.parameters[:1])
    record = run_sweep(spec, tmp_path)
    names = sorted(p.split("/")[-1] for p in record["files"])
    assert names == ["sweep.csv", "sweep.json", "sweep_histograms.png", "sweep_vs_events_0_mass.png"]


def test_every_metric_panel_of_the_sweep_figures_shows_every_vehicle():
    """Each panel is titled by its metric and holds one point (or one count) per vehicle: the
    figures were once saved with every panel empty (an iterator of axes walked twice)."""
    from aerialmanip.plots import sweep_histogram_figure, sweep_scatter_figure

    rows = [{"status": "completed", "mass": m, "rmse": 2.0 * m, "peak": 1.0 + m} for m in (0.1, 0.2, 0.3)]
    rows[1]["status"] = "diverged"
    figure = sweep_scatter_figure(rows, "mass", ["rmse", "peak"], "x")
    panels = [ax for ax in figure.axes if ax.get_title()]
    assert [ax.get_title() for ax in panels] == ["rmse", "peak"]
    for ax, metric in zip(panels, ("rmse", "peak")):
        (points,) = ax.collections
        np.testing.assert_array_equal(points.get_offsets(), [[row["mass"], row[metric]] for row in rows])
    histograms = [ax for ax in sweep_histogram_figure(rows, ["rmse", "peak"], "x").axes if ax.get_title()]
    assert [sum(bar.get_height() for bar in ax.patches) for ax in histograms] == [3, 3]


@pytest.mark.parametrize("text, problem", [
    ('name = "x"\nscenario = "arm-sweep"\n[[parameters]]\npath = "events[3].mass"\nvalues = [1.0]\n', "not in the scenario"),
    ('name = "x"\nscenario = "arm-sweep"\n[[parameters]]\npath = "duration"\ndistribution = "cauchy"\nlow = 1\nhigh = 2\n', "unknown distribution"),
    ('name = "x"\nscenario = "arm-sweep"\n[[parameters]]\npath = "duration"\nvalues = [-1.0]\n', "duration must be positive"),
    ('name = "x"\nscenario = "arm-sweep"\n[[parameters]]\npath = "gains.se3.k_q"\nvalues = [1.0]\n', "no gain 'se3.k_q'"),
    ('name = "x"\nscenario = "arm-sweep"\nspeed = 3\n', "unknown field 'speed'"),
])
def test_bad_specs_are_one_line_with_exit_code_2(tmp_path, capsys, text, problem):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    assert main(["sweep", str(path), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("aerialmanip sweep: error: ") and problem in err and "\n" not in err


def test_builtin_sweeps_have_their_documented_shape():
    payload, gust = load_spec("payload-sweep"), load_spec("gust-sweep")
    assert payload.count() == 256 and gust.count() == 256
    masses = [payload.values(k)["events[0].mass"] for k in range(256)]
    assert 0.0 <= min(masses) < 0.02 and 0.28 < max(masses) < 0.3
    with pytest.raises(ConfigError, match="unknown sweep"):
        load_spec("no-such-sweep")


@pytest.mark.parametrize("name, literal", [("thesis-4.1", False), ("thesis-4.1", True), ("thesis-4.2", True),
                                           ("arm-sweep", False), ("figure8-grasp", False), ("pick-and-place", False),
                                           ("wall-push", False)])
def test_a_written_scenario_file_reads_back_as_the_same_scenario(tmp_path, name, literal):
    from aerialmanip import scenarios
    from aerialmanip.scenarios.files import load_scenario_file, write_scenario_file

    scenario = scenarios.get(name, literal=literal).replace(gains={"set": "default", "se3": {"k_x": [30.0, 30.0, 22.5]}})
    assert load_scenario_file(write_scenario_file(scenario, tmp_path / "s.json")) == scenario
    with pytest.raises(ConfigError, match="written as .json"):
        write_scenario_file(scenario, tmp_path / "s.toml")


def test_gain_overrides_reach_the_stack_and_are_checked(robot):
    from aerialmanip.stack.gains import gain_set

    gains = gain_set({"set": "default", "force_observer": {"K_F": [16.0, 25.0, 36.0]}}, robot)
    assert gains.force_observer.K_F == (16.0, 25.0, 36.0) and gains.se3 == gain_set("default", robot).se3
    with pytest.raises(ConfigError, match="K_Q: unknown gain"):
        gain_set({"force_observer": {"K_Q": 1.0}}, robot)
    with pytest.raises(ConfigError):
        gain_set({"force_observer": {"K_F": -1.0}}, robot)


def test_large_sweeps_run_in_consecutive_batches(mixed, monkeypatch):
    from aerialmanip.sweep import batch

    vehicles = make_vehicles(mixed.replace(vehicles=3, duration=0.1))
    whole = run_vehicles(vehicles)
    monkeypatch.setattr(batch, "MAX_LANES", 2)
    assert rows_equal(whole, run_vehicles(vehicles), 0.0) is None


def _lanes(vehicles):
    from aerialmanip.sim.run import Run
    from aerialmanip.sweep.batch import Lane

    built, robots = [], {}
    for vehicle in vehicles:
        scenario, robot = vehicle.build(robots=robots)
        built.append(Lane(vehicle, Run(scenario, robot=robot)))
    return built


@pytest.mark.parametrize("integrator", ["rk4", "euler"])
def test_every_logged_channel_of_a_batch_equals_its_simulator(mixed, integrator):
    """Not only the summary rows: the compiled log (state, references, stack output, and the
    truth from the base's Newton-Euler balance) equals the contract stepper's rnea-based log,
    sample by sample, through a pick-up (a lane's plant changes) and a gust."""
    from aerialmanip.sim.simulator import Simulator
    from aerialmanip.sim.steppers import ContractStepper
    from aerialmanip.sweep.batch import BatchRun

    spec = mixed.replace(base=dict(mixed.base, sim={"integrator": integrator}))
    lanes = _lanes(make_vehicles(spec))
    assert all(lane.sim.batchable for lane in lanes)
    BatchRun(lanes, threads=1).run()
    for lane in lanes:
        batch = lane.sim.result()
        scenario, robot = lane.vehicle.build()
        contract = Simulator(scenario, robot=robot)
        contract.stepper = ContractStepper()  # pin.aba, pin.rnea and the integrators' Python steps
        alone = contract.run()
        assert batch.meta["status"] == alone.meta["status"] == "completed"
        assert batch.meta["steps"] == alone.meta["steps"]
        assert batch.channels.keys() == alone.channels.keys()
        for key, expected in alone.channels.items():
            actual = batch.channels[key]
            assert actual.dtype == expected.dtype and actual.shape == expected.shape, key
            scale = max(float(np.max(np.abs(expected), initial=0.0)), 1e-12)
            np.testing.assert_allclose(actual, expected, rtol=1e-9, atol=1e-9 * scale, err_msg=key)


def test_without_the_compiled_plant_every_vehicle_flies_alone_with_a_notice(mixed, monkeypatch, capsys):
    """Where aerialmanip.native cannot be built, a sweep says so in one notice line and flies each
    vehicle on its own Simulator through the stack contract: the same rows to 1e-9."""
    from aerialmanip import native
    from aerialmanip.sweep import batch

    spec = mixed.replace(vehicles=3, duration=0.3)
    vehicles = make_vehicles(spec)
    together = run_vehicles(vehicles)
    capsys.readouterr()

    def unavailable(*args):
        raise native.Unavailable("no C++ compiler (install g++, or set CXX)")

    used = []
    monkeypatch.setattr(native, "BatchDynamics", unavailable)
    monkeypatch.setattr(native, "_NOTICED", set())
    monkeypatch.setattr(batch.BatchRun, "__init__", lambda *args: used.append(args))
    alone = run_vehicles(vehicles)
    notices = [line for line in capsys.readouterr().err.splitlines() if "notice" in line]
    assert notices == ["aerialmanip: notice: compiled plant unavailable, runs step through the stack contract "
                       "(no C++ compiler (install g++, or set CXX))"]
    assert not used  # no batch was made
    assert rows_equal(together, alone, RTOL, ATOL) is None


def test_runs_a_batch_cannot_step_run_alone_and_equal_their_simulator(mixed):
    """A lane with motor lag (or sensors) is not batched: it flies alone, with the same rows."""
    spec = mixed.replace(vehicles=2, duration=0.2, base=dict(mixed.base, plant={"motor_time_constant": 0.02}))
    vehicles = make_vehicles(spec)
    assert not any(lane.sim.batchable for lane in _lanes(vehicles))
    assert rows_equal(run_vehicles(vehicles, engine="serial"), run_vehicles(vehicles), RTOL, ATOL) is None


def test_ctrl_c_in_a_batch_keeps_what_every_vehicle_flew(mixed):
    """A KeyboardInterrupt mid-run ends every vehicle 'interrupted' at the same step, each with
    its log so far, equal to its Simulator stopped at that step."""
    from aerialmanip.sim.simulator import Simulator
    from aerialmanip.sweep.batch import BatchRun

    lanes = _lanes(make_vehicles(mixed.replace(vehicles=2)))
    total = lanes[0].sim.total_steps

    def interrupt(done, total):
        if done >= total // 2:
            raise KeyboardInterrupt

    BatchRun(lanes, threads=1).run(progress=interrupt)
    for lane in lanes:
        result = lane.sim.result()
        assert result.meta["status"] == "interrupted" and "interrupted at t =" in result.meta["message"]
        steps = result.meta["steps"]
        assert total // 2 <= steps < total
        scenario, robot = lane.vehicle.build()
        alone = Simulator(scenario, robot=robot)
        alone.run(until=steps * scenario.sim.dt)
        expected = alone.result().channels
        assert len(result.t) == len(expected["t"]) > 0
        np.testing.assert_allclose(result.channels["q"], expected["q"], rtol=1e-9, atol=1e-12)
        assert lane.row()["status"] == "interrupted"


def test_a_lane_whose_pick_up_cannot_attach_ends_diverged_and_the_others_fly_on(robot, native_built):
    """A payload on a frame the robot lacks (refused before any run that reads a scenario file;
    here a Run built directly, as a crafted model would be) ends that vehicle diverged at the
    pick-up step, naming the frame; the batch's other vehicle completes its flight."""
    from aerialmanip import scenarios
    from aerialmanip.sim.lanes import LaneStepper
    from aerialmanip.sim.run import Run
    from aerialmanip.sim.scenario import Payload

    base = scenarios.get("arm-sweep").replace(duration=0.2)
    good = Run(base.replace(events=(Payload(time=0.1, mass=0.1),)), robot=robot)
    bad = Run(base.replace(events=(Payload(time=0.1, mass=0.1, frame="no_such_frame"),)), robot=robot)
    LaneStepper([good, bad], threads=1).advance(good.total_steps)
    assert good.result().meta["status"] == "completed" and good.payload_mass == 0.1
    result = bad.result()
    assert result.meta["status"] == "diverged" and "no_such_frame" in result.meta["message"]
    assert result.meta["steps"] == 200 and result.t[-1] < 0.1
