"""The MAVLink endpoint: aerialmanip's live vehicle, seen from the wire as a PX4 SITL drone.

QGroundControl, MAVSDK and pymavlink programs fly the live session through it with no
code of ours.  It is a front end of the live session (``docs/mavlink.md``,
``commands-spec``): it reads the session's state broadcast for telemetry and turns
MAVLink input, through the PX4-like flight-mode machine of :mod:`aerialmanip.live.px4`
(PX4's commander and navigator, pure), into setpoints for the session.  It talks to the
session only through a :class:`SessionPort`.

Its parts follow PX4's mavlink module: :mod:`~aerialmanip.live.mavlink_link` (the
connections, signing, the geodetic origin), :mod:`~aerialmanip.live.mavlink_receiver`
(one handler per message and per command), :mod:`~aerialmanip.live.mavlink_streams`
(one encoder per telemetry message, its default rate beside it); this module runs them:
a receive thread per link and one tick (the machine's update, then the due telemetry).
The command line's options are the command line's (``aerialmanip.cli_input``).

Wire: MAVLink 2 (pymavlink), system 1 component 1 (autopilot), NED world / FRD body
(:mod:`aerialmanip.frames` converts), global positions from a geodetic origin through
pymap3d's ENU tangent plane.  Every link (pymavlink connection string) gets the
telemetry; replies go to the link that asked.  Garbage, bad CRCs, bad signatures and
valid messages with absurd fields are dropped and counted in :attr:`MavlinkEndpoint.dropped`;
no input stops the endpoint.
"""

from __future__ import annotations

import math
import threading
import time
from collections import Counter, deque
from typing import Protocol

import numpy as np

from ..errors import ConfigError
from . import mission, px4
from .mavlink_link import PX4_SITL_ORIGIN, GeodeticOrigin, Link, expand_urls, load_signing_key, require_libraries
from .mavlink_receiver import Receiver
from .mavlink_streams import DEFAULT_RATES_HZ, STREAMS, TICK_HZ, GeodeticCache, Sample, encode

__all__ = ["PX4_SITL_ORIGIN", "DEFAULT_RATES_HZ", "GeodeticOrigin", "MavlinkEndpoint", "MavlinkFrontEnd", "SessionLink",
           "SessionPort", "expand_urls", "load_signing_key"]

CATCH_UP_S = 0.1
"""A tick late by less than this is made up at once (streams keep their average rate);
later than this, the schedule restarts from now."""
STATE_FRESH_S = 0.5
"""A session state newer than this (wall clock, s) is fresh: telemetry and the machine use it."""


class SessionPort(Protocol):
    """What the endpoint needs of the live session (its two channels).

    ``submit(fields)``: a setpoint, as a dict of :class:`~aerialmanip.live.commands.Setpoint`
    fields (ENU, SI); the port adds ``source="mavlink"``.  ``hold()``: the failsafe hold.
    ``state()``: the latest state broadcast (dict, commands-spec) or None before the first.
    ``takeover()``: make this client the session's operator.  ``gripper(grab)``: close
    (True) or open the gripper.
    """

    def submit(self, fields: dict) -> None: ...

    def hold(self) -> None: ...

    def state(self) -> dict | None: ...

    def takeover(self) -> None: ...

    def gripper(self, grab: bool) -> None: ...


class MavlinkEndpoint:
    """The vehicle side of MAVLink for one live session (module doc).

    port : the session (:class:`SessionPort`).  urls : pymavlink connection strings (or ``px4``).
    q_arm_lower, q_arm_upper (n_arm,) rad: the joint ranges actuators 1..n_arm map onto (the
    session commands the joints only this far: pass its range, :class:`MavlinkFrontEnd` does).
    origin : geodetic origin of W.  key : MAVLink 2 signing key (32 bytes) or None.
    params : overrides of :data:`aerialmanip.live.px4.PARAMS` by name.  ground_z : the ground, m (W)
    (in a world: the base's height standing on it).  world : the session flies a world (contact).
    """

    def __init__(self, port: SessionPort, urls: list[str], q_arm_lower, q_arm_upper, origin: GeodeticOrigin = GeodeticOrigin(),
                 key: bytes | None = None, params: dict | None = None, ground_z: float = 0.0, world: bool = False):
        self.port = port
        self.origin = origin
        self.key = key
        self.machine = px4.Px4Machine(px4.Parameters(params), np.asarray(q_arm_lower, float), np.asarray(q_arm_upper, float),
                                      ground_z=ground_z, world=world, origin=origin)
        self.missions = mission.MissionProtocol(self.machine.plans)
        """The mission protocol's state (uploads in progress) over the machine's plans."""
        self.links = [Link(url, key) for url in expand_urls(urls)]
        self.periods = {name: stream.default_period for name, stream in STREAMS.items()}
        """Each stream's period, s (inf: off)."""
        self.dropped: Counter[str] = Counter()
        self.received: Counter[str] = Counter()
        self.errors: deque[str] = deque(maxlen=20)
        """The last errors behind ``dropped["handler_error"]`` / ``["tick_error"]``, for diagnosis."""
        self._lock = threading.RLock()
        self._running = False
        self._threads: list[threading.Thread] = []
        self._due: dict[str, float] = {}
        self._view: px4.VehicleView | None = None
        self._state_fresh_at = -math.inf
        self._last_state_t = None
        self._geodetic = GeodeticCache(origin)
        self._announced = 0
        self.receiver = Receiver(self)

    # -- life -----------------------------------------------------------------------------------
    def start(self) -> "MavlinkEndpoint":
        self._running = True
        for link in self.links:
            self._threads.append(threading.Thread(target=self._receive_loop, args=(link,), daemon=True, name=f"mavlink-rx {link.url}"))
        self._threads.append(threading.Thread(target=self._tick_loop, daemon=True, name="mavlink-tick"))
        for thread in self._threads:
            thread.start()
        return self

    def stop(self) -> None:
        self._running = False
        for thread in self._threads:
            thread.join(timeout=2.0)
        for link in self.links:
            link.close()

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()

    # -- loops ----------------------------------------------------------------------------------
    def _receive_loop(self, link: Link) -> None:
        while self._running:
            try:
                message = link.conn.recv_match(blocking=True, timeout=0.05)
            except Exception:  # a broken socket read must not end the vehicle  # noqa: BLE001
                self.dropped["read_error"] += 1
                time.sleep(0.01)
                continue
            if message is None:
                continue
            try:
                with self._lock:
                    self.receiver.handle(link, message)
                    self._flush_commands()
                    self._announce_mission()
            except Exception as exc:  # a message we could not handle is dropped, never fatal  # noqa: BLE001
                self.dropped["handler_error"] += 1
                self.errors.append(f"{message.get_type()}: {exc!r}")

    def _tick_loop(self) -> None:
        period = 1.0 / TICK_HZ
        deadline = time.monotonic()
        while self._running:
            now = time.monotonic()
            try:
                with self._lock:
                    self._refresh_state(now)
                    self.machine.update(self.clock(), self._view if self._state_is_fresh(now) else None)
                    self._flush_commands()
                    self._announce_events()
                    self.receiver.send_mission(self.missions.poll(now))
                    self._announce_mission()
                    self._send_due_telemetry(now)
            except Exception as exc:  # noqa: BLE001 - keep flying; counted
                self.dropped["tick_error"] += 1
                self.errors.append(f"tick: {exc!r}")
            deadline += period
            delay = deadline - time.monotonic()
            if delay < -CATCH_UP_S:
                deadline = time.monotonic()  # far behind: start afresh rather than burst
            elif delay > 0:
                time.sleep(delay)
            # a little behind (a loaded machine): the next ticks run at once, the rates hold

    def _announce_events(self) -> None:
        """Each mode change as a STATUSTEXT (QGC shows them; failsafes as warnings, a geofence breach as critical)."""
        events = self.machine.events
        for event in events[self._announced:]:
            severity = 4 if event.reason.startswith("failsafe") or "took control" in event.reason else 6  # WARNING / INFO
            if event.reason.startswith("geofence"):
                severity = 2  # MAV_SEVERITY_CRITICAL
            elif event.reason.startswith("battery"):
                severity = 4 if event.reason.startswith("battery low") else 2  # PX4: low warns, critical/emergency critical
            self.broadcast_text(severity, f"{event.mode}: {event.reason}")
        self._announced = len(events)

    def broadcast_text(self, severity: int, text: str) -> None:
        """A STATUSTEXT (MAV_SEVERITY, at most 50 characters) on every link."""
        self.broadcast(self.links[0].conn.mav.statustext_encode(severity, text[:50].encode("ascii", "replace")))

    def broadcast(self, message) -> None:
        """One message on every link."""
        for link in self.links:
            link.send(message)

    def _announce_mission(self) -> None:
        """MISSION_ITEM_REACHED for each item done, MISSION_CURRENT when the current item changes (both broadcast)."""
        mav = self.links[0].conn.mav
        for kind, seq in self.machine.mission_reports:
            message = mav.mission_item_reached_encode(seq) if kind == "reached" else mav.mission_current_encode(*self.machine.mission_status())
            for link in self.links:
                link.send(message)
        self.machine.mission_reports.clear()

    def _refresh_state(self, now: float) -> None:
        state = self.port.state()
        if state is None:
            return
        if state.get("t") != self._last_state_t:
            self._last_state_t = state.get("t")
            self._state_fresh_at = now
        self._view = px4.VehicleView.from_state(state)

    def _state_is_fresh(self, now: float) -> bool:
        return self._view is not None and now - self._state_fresh_at < STATE_FRESH_S

    def _flush_commands(self) -> None:
        for kind, fields in self.machine.take_commands():
            if kind == "hold":
                self.port.hold()
            elif kind == "takeover":
                self.port.takeover()
            elif kind in ("grip", "ungrip"):
                self.port.gripper(kind == "grip")
            else:
                self.port.submit(fields)

    # -- what the receiver uses -------------------------------------------------------------------
    def clock(self) -> float:
        """The vehicle's clock, s: the session's simulated time (its latest state's), as PX4
        SITL's in lockstep; every timer of the machine runs on it (0 before the first state)."""
        return self._view.t if self._view is not None else 0.0

    @property
    def view(self) -> px4.VehicleView | None:
        """The latest vehicle state (fresh or not), None before the first."""
        return self._view

    def set_signing_key(self, key: bytes | None, initial_timestamp: int = 0) -> None:
        """MAVLink 2 signing with ``key`` (32 bytes) on every link from now on; None: off."""
        self.key = key
        for link in self.links:
            link.set_key(key, initial_timestamp)

    def set_period(self, name: str, period: float) -> None:
        """Send stream ``name`` every ``period`` s from now on (inf: never)."""
        self.periods[name] = period
        self._due.pop(name, None)

    # -- telemetry ------------------------------------------------------------------------------
    def _send_due_telemetry(self, now: float) -> None:
        for name, period in self.periods.items():
            if period == math.inf:
                continue
            due = self._due.get(name, now)
            if now + 1e-4 < due:
                continue
            self._due[name] = due + period if now - due < max(period, CATCH_UP_S) else now + period
            message = self.telemetry(name, now)
            for each in message if isinstance(message, list) else [message]:
                if each is not None:
                    for link in self.links:
                        link.send(each)

    def telemetry(self, name: str, now: float | None = None):
        """The message (or list of messages) of stream ``name`` now (``now``: wall clock, monotonic s;
        None: now), None if there is nothing to say (yet)."""
        now = time.monotonic() if now is None else now
        view = self._view if self._state_is_fresh(now) else None
        return encode(name, self.links[0].conn.mav, Sample(self.machine, view, now, self._geodetic, self.dropped))



# -- the live session as a SessionPort, and the endpoint as one of its front ends ------------
class SessionLink:
    """A :class:`SessionPort` over a :class:`~aerialmanip.live.session.LiveSession`: its
    state broadcast (subscribed here, so build this before ``session.start()``) and its
    input queue, as client ``mavlink``."""

    def __init__(self, session):
        self.session = session
        self._states = session.subscribe()
        self._latest: dict | None = None
        self.refused = 0
        self.ended = ""
        self._running = True
        self._thread = threading.Thread(target=self._drain, daemon=True, name="mavlink-states")
        self._thread.start()

    def _drain(self) -> None:
        import queue
        while self._running:
            try:
                message = self._states.get(timeout=0.2)
            except queue.Empty:
                continue
            except (EOFError, OSError):
                return
            if message.get("type") == "state":
                self._latest = message
            elif message.get("type") == "stopped":
                self.ended = str(message.get("reason", "stopped"))

    def state(self) -> dict | None:
        return None if self.ended else self._latest

    def submit(self, fields: dict) -> None:
        from .commands import Setpoint
        plain = {k: (tuple(float(x) for x in v) if isinstance(v, np.ndarray) else v) for k, v in fields.items()}
        try:
            setpoint = Setpoint(source=px4.CLIENT_ID, **plain)
        except ConfigError:
            self.refused += 1
            return
        self.session.send(px4.CLIENT_ID, setpoint)

    def hold(self) -> None:
        from .commands import Control
        self.session.send(px4.CLIENT_ID, Control("failsafe", reason="MAVLink operator lost"))

    def takeover(self) -> None:
        from .commands import Control
        self.session.send(px4.CLIENT_ID, Control("takeover", reason="MAVLink command"))

    def gripper(self, grab: bool) -> None:
        from .commands import Control
        self.session.send(px4.CLIENT_ID, Control("gripper_close" if grab else "gripper_open", reason="MAVLink DO_GRIPPER"))

    def close(self) -> None:
        self._running = False
        self._thread.join(timeout=1.0)

class MavlinkFrontEnd:
    """The endpoint as a front end of the ``teleop`` command: built before
    ``session.start()``, then ``start()``, ``description``, ``stop()``.

    urls : pymavlink connection strings (default ``px4``).  key : signing key or None.
    origin : the geodetic origin of W (default PX4 SITL's).  params : parameter overrides.
    The ground the vehicle lands on: in a world scenario, the world's ground (the vehicle
    stands on its feet there); else the session geofence's floor (no ground contact).
    """

    def __init__(self, session, *, robot=None, urls: list[str] | None = None, key: bytes | None = None,
                 origin: GeodeticOrigin | None = None, params: dict | None = None):
        from ..robot import load
        from .commands import JOINT_LIMIT_MARGIN
        require_libraries()
        urls = expand_urls(urls or ["px4"])
        robot = robot if robot is not None else load(session.scenario.robot)
        world = session.scenario.world
        if world is not None and world.ground is not None:
            from ..scenarios.world import STANDING_HEIGHT
            ground_z = world.ground.height + STANDING_HEIGHT  # the base's height standing on its feet
        else:
            ground_z = float(session.options.limits.geofence_min_W[2])
        self.link = SessionLink(session)
        # actuator -1 / +1: the extremes the session commands, JOINT_LIMIT_MARGIN inside the limits
        from ..stack.stacks import plant_rotors
        rotors = plant_rotors(session.scenario.rotor_layout, robot)
        self.endpoint = MavlinkEndpoint(self.link, urls, robot.q_arm_lower + JOINT_LIMIT_MARGIN, robot.q_arm_upper - JOINT_LIMIT_MARGIN,
                                        origin=origin or GeodeticOrigin(), key=key, params=params, ground_z=ground_z,
                                        world=world is not None)
        if rotors:
            self.endpoint.machine.rotor_max_thrust = np.array([r.max_thrust for r in rotors], float)

    @property
    def description(self) -> str:
        signed = ", signed" if self.endpoint.key is not None else ""
        return "MAVLink: " + ", ".join(link.url for link in self.endpoint.links) + signed + " (docs/mavlink.md)"

    def start(self) -> "MavlinkFrontEnd":
        self.endpoint.start()
        return self

    def stop(self) -> None:
        self.endpoint.stop()
        self.link.close()

