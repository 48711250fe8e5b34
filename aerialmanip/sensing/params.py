"""Sensor and estimator parameters: frozen dataclasses, SI units, checked on construction.

The defaults of the IMU are those of the TDK InvenSense ICM-42688-P (datasheet
DS-000347, the IMU of many PX4/ArduPilot flight controllers); quantities the datasheet
does not give (bias random walks) are marked as assumed.  See docs/sensing.md.

Noise conventions (continuous-time, as Allan variance reads them):

* white noise: a density N (unit/sqrt(Hz)); a sample at rate f has std N sqrt(f);
  the Allan deviation is N / sqrt(tau).
* bias random walk: a density K (unit/s/sqrt(Hz)); over a sample period dt the bias
  steps by K sqrt(dt) * xi; the Allan deviation is K sqrt(tau / 3).
* turn-on bias: a constant drawn once per run, each axis Gaussian with this std.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

from ..errors import ConfigError
from ..params import non_negative_number, positive_number, show, vector3

DEG = math.pi / 180.0
G0 = 9.80665
"""Standard gravity as datasheets use it for g and ug, m/s^2."""

SENSING_MODES = ("truth", "sensors")
FIX_KINDS = ("mocap", "gnss")


def _check_fields(instance, positive=(), non_negative=(), optional_positive=()) -> None:
    owner = type(instance).__name__
    for name in positive:
        object.__setattr__(instance, name, positive_number(owner, name, getattr(instance, name)))
    for name in non_negative:
        object.__setattr__(instance, name, non_negative_number(owner, name, getattr(instance, name)))
    for name in optional_positive:
        if getattr(instance, name) is not None:
            object.__setattr__(instance, name, positive_number(owner, name, getattr(instance, name)))


@dataclass(frozen=True)
class InertialChannelParams:
    """One IMU channel (gyroscope or accelerometer), identical on its 3 axes.

    noise_density : white noise, unit/sqrt(Hz) (gyro rad/s/sqrt(Hz), accel m/s^2/sqrt(Hz)).
    bias_random_walk : unit/s/sqrt(Hz) (gyro rad/s^2/sqrt(Hz), accel m/s^3/sqrt(Hz)).
    turn_on_bias : std of the constant bias drawn at start, unit.
    saturation : full-scale range, unit; readings are clipped to +- this.
    """

    noise_density: float
    bias_random_walk: float
    turn_on_bias: float
    saturation: float

    def __post_init__(self):
        _check_fields(self, positive=("saturation",), non_negative=("noise_density", "bias_random_walk", "turn_on_bias"))


def icm42688p_gyro() -> InertialChannelParams:
    """ICM-42688-P gyroscope: 2.8 mdps/sqrt(Hz) rate noise density, +-2000 dps full scale,
    +-0.5 dps initial zero-rate output tolerance (used as the 1-sigma turn-on bias);
    bias random walk 2e-5 rad/s^2/sqrt(Hz): ASSUMED (not a datasheet quantity)."""
    return InertialChannelParams(noise_density=2.8e-3 * DEG, bias_random_walk=2e-5, turn_on_bias=0.5 * DEG, saturation=2000.0 * DEG)


def icm42688p_accel() -> InertialChannelParams:
    """ICM-42688-P accelerometer: 70 ug/sqrt(Hz) noise density, +-16 g full scale, +-20 mg
    initial zero-g offset (used as the 1-sigma turn-on bias); bias random walk
    1e-3 m/s^3/sqrt(Hz): ASSUMED (not a datasheet quantity)."""
    return InertialChannelParams(noise_density=70e-6 * G0, bias_random_walk=1e-3, turn_on_bias=20e-3 * G0, saturation=16.0 * G0)


@dataclass(frozen=True)
class ImuParams:
    """An IMU at the body origin, axes along B (FLU). rate : samples per second, Hz."""

    gyro: InertialChannelParams = field(default_factory=icm42688p_gyro)
    accel: InertialChannelParams = field(default_factory=icm42688p_accel)
    rate: float = 1000.0

    def __post_init__(self):
        _check_fields(self, positive=("rate",))


@dataclass(frozen=True)
class PositionFixParams:
    """A position fix of the body origin in W, optionally attitude and velocity.

    kind : 'mocap' or 'gnss' (a label; what is measured is set by the fields).
    rate : Hz.  latency : s between the instant measured and the fix's arrival.
    position_noise : (3,) white-noise std per axis, m (x, y, z of W).
    attitude_noise : std of the attitude error (rotation vector, each axis), rad, or None
    (no attitude in the fix).  velocity_noise : (3,) std per axis, m/s, or None.
    """

    kind: str = "mocap"
    rate: float = 100.0
    latency: float = 0.01
    position_noise: tuple[float, float, float] = (1e-3, 1e-3, 1e-3)
    attitude_noise: float | None = 0.1 * DEG
    velocity_noise: tuple[float, float, float] | None = None

    def __post_init__(self):
        if self.kind not in FIX_KINDS:
            raise ConfigError(f"PositionFixParams.kind must be one of {', '.join(FIX_KINDS)}, got {show(self.kind)}")
        _check_fields(self, positive=("rate",), non_negative=("latency",), optional_positive=("attitude_noise",))
        object.__setattr__(self, "position_noise", vector3("PositionFixParams", "position_noise", self.position_noise))
        if self.velocity_noise is not None:
            object.__setattr__(self, "velocity_noise", vector3("PositionFixParams", "velocity_noise", self.velocity_noise))


@dataclass(frozen=True)
class HeadingParams:
    """A heading (yaw of R_WB, ZYX) source: a compass or a dual-antenna GNSS.

    rate : Hz.  noise : white-noise std, rad.
    """

    rate: float = 50.0
    noise: float = 1.0 * DEG

    def __post_init__(self):
        _check_fields(self, positive=("rate", "noise"))


@dataclass(frozen=True)
class EncoderParams:
    """Joint encoders: counts_per_turn (resolution 2 pi / counts, rad), rate (Hz),
    rate_cutoff: cut-off of the first-order low-pass on the difference quotient that
    gives the joint rates, Hz."""

    counts_per_turn: int = 4096
    rate: float = 1000.0
    rate_cutoff: float = 30.0

    def __post_init__(self):
        if isinstance(self.counts_per_turn, bool) or not isinstance(self.counts_per_turn, int) or self.counts_per_turn < 2:
            raise ConfigError(f"EncoderParams.counts_per_turn must be an integer >= 2, got {show(self.counts_per_turn)}")
        _check_fields(self, positive=("rate", "rate_cutoff"))

    @property
    def resolution(self) -> float:
        """One count, rad."""
        return 2.0 * math.pi / self.counts_per_turn


@dataclass(frozen=True)
class EstimatorParams:
    """The error-state Kalman filter's initial uncertainty (1-sigma) and buffer.

    position (m), velocity (m/s), attitude (rad, each axis of the rotation-vector error).
    The bias uncertainties are the IMU's turn-on biases.  The filter starts at the truth
    plus an error drawn from this covariance (as after an alignment phase).
    history : s of IMU samples kept to re-propagate after a late fix (>= the latency).
    accel_noise_inflation : the filter's accelerometer white-noise density is the
    sensor's times this (1: the exact model; > 1 covers what the point-sampled
    accelerometer misses between samples in closed loop, docs/sensing.md).
    """

    position: float = 0.02
    velocity: float = 0.05
    attitude: float = 1.0 * DEG
    history: float = 0.25
    accel_noise_inflation: float = 1.0

    def __post_init__(self):
        _check_fields(self, positive=("position", "velocity", "attitude", "history", "accel_noise_inflation"))


def mocap_fix() -> PositionFixParams:
    """Motion capture indoors: 100 Hz, 10 ms latency, 1 mm and 0.1 deg white noise."""
    return PositionFixParams(kind="mocap", rate=100.0, latency=0.01, position_noise=(1e-3,) * 3, attitude_noise=0.1 * DEG)


def gnss_fix() -> PositionFixParams:
    """Standalone GNSS (not RTK): 10 Hz, 110 ms latency (PX4's EKF2_GPS_DELAY default),
    1.0 m horizontal and 1.5 m vertical position noise, 0.1 m/s velocity noise."""
    return PositionFixParams(kind="gnss", rate=10.0, latency=0.11, position_noise=(1.0, 1.0, 1.5), attitude_noise=None,
                             velocity_noise=(0.1, 0.1, 0.1))


PRESETS = ("mocap", "gnss")


@dataclass(frozen=True)
class SensingConfig:
    """How the control stack perceives the vehicle.

    mode : 'truth' (the plant's exact state, the default) or 'sensors' (an IMU, a position
    fix, a heading source and encoders through the estimator).  seed : the noise seed.
    heading : None for no heading source (mocap's attitude carries the heading).
    """

    mode: str = "truth"
    imu: ImuParams = field(default_factory=ImuParams)
    fix: PositionFixParams = field(default_factory=mocap_fix)
    heading: HeadingParams | None = None
    encoders: EncoderParams = field(default_factory=EncoderParams)
    estimator: EstimatorParams = field(default_factory=EstimatorParams)
    seed: int = 0

    def __post_init__(self):
        if self.mode not in SENSING_MODES:
            raise ConfigError(f"sensing mode must be one of {', '.join(SENSING_MODES)}, got {show(self.mode)}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ConfigError(f"sensing seed must be a non-negative integer, got {show(self.seed)}")
        if self.fix.latency > self.estimator.history:
            raise ConfigError(f"sensing: fix latency {self.fix.latency:g} s exceeds the estimator's history {self.estimator.history:g} s")

    @property
    def sensors(self) -> bool:
        return self.mode == "sensors"

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def preset(name: str, **changes) -> SensingConfig:
    """'mocap' (motion capture with attitude) or 'gnss' (GNSS with a 1-deg heading source),
    both with the ICM-42688-P IMU and 4096-count encoders, mode 'sensors'."""
    if name == "mocap":
        base = SensingConfig(mode="sensors", fix=mocap_fix(), heading=None)
    elif name == "gnss":
        base = SensingConfig(mode="sensors", fix=gnss_fix(), heading=HeadingParams())
    else:
        raise ConfigError(f"unknown sensing preset '{name}': choose one of {', '.join(PRESETS)}")
    return dataclasses.replace(base, **changes)


_TABLES = {"imu": ImuParams, "fix": PositionFixParams, "heading": HeadingParams, "encoders": EncoderParams,
           "estimator": EstimatorParams}


def sensing_from_dict(data, where: str = "sensing") -> SensingConfig:
    """A :class:`SensingConfig` from a scenario file's table::

        [sensing]
        mode = "sensors"          # truth | sensors
        preset = "gnss"           # mocap | gnss: the starting point the tables below change
        seed = 3
        [sensing.imu.gyro]
        noise_density = 1e-3      # rad/s/sqrt(Hz)
        [sensing.fix]
        latency = 0.05

    ``heading = false`` removes the heading source.  A plain string is a preset name ('truth', 'mocap', 'gnss').
    """
    if isinstance(data, str):
        return SensingConfig() if data == "truth" else preset(data)
    if not isinstance(data, dict):
        raise ConfigError(f"{where}: expected a table or one of truth, {', '.join(PRESETS)}; got {show(data)}")
    known = {"mode", "preset", "seed", *_TABLES}
    unknown = sorted(set(data) - known)
    if unknown:
        raise ConfigError(f"{where}.{unknown[0]}: unknown field; expected one of {', '.join(sorted(known))}")
    config = preset(data["preset"]) if "preset" in data else SensingConfig(mode="sensors")
    changes = {key: data[key] for key in ("mode", "seed") if key in data}
    for key, cls in _TABLES.items():
        if key in data:
            changes[key] = _table(cls, getattr(config, key), data[key], f"{where}.{key}")
    return dataclasses.replace(config, **changes)


def _table(cls, current, values, where: str):
    if cls is HeadingParams and values in (None, False, "none"):
        return None  # heading = false: no heading source
    if not isinstance(values, dict):
        raise ConfigError(f"{where}: expected a table, got {show(values)}")
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(values) - names)
    if unknown:
        raise ConfigError(f"{where}.{unknown[0]}: unknown field; expected one of {', '.join(sorted(names))}")
    base = current if current is not None else cls()
    values = dict(values)
    for name in ("gyro", "accel"):
        if name in values:
            values[name] = _table(InertialChannelParams, getattr(base, name), values[name], f"{where}.{name}")
    for name in ("position_noise", "velocity_noise"):
        if isinstance(values.get(name), list):
            values[name] = tuple(values[name])
    try:
        return dataclasses.replace(base, **values)
    except (ConfigError, TypeError, ValueError) as error:
        raise ConfigError(f"{where}: {error}") from None


CHOICES = ("truth", "sensors", *PRESETS)
"""The command line's ``--sensing`` values."""


def sensing_choice(current: SensingConfig, choice: str) -> SensingConfig:
    """``--sensing``: 'truth', 'sensors' (the scenario's sensor tables, mode 'sensors'), or a
    preset ('mocap', 'gnss') with the scenario's seed."""
    if choice == "truth":
        return dataclasses.replace(current, mode="truth")
    if choice == "sensors":
        return dataclasses.replace(current, mode="sensors")
    if choice in PRESETS:
        return preset(choice, seed=current.seed)
    raise ConfigError(f"--sensing must be one of {', '.join(CHOICES)}, got {show(choice)}")
