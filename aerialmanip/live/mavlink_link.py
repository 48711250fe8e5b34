"""MAVLink's link layer for the live vehicle: the connections, signing, the geodetic origin.

The vehicle is system 1, component 1 (the autopilot) on every link; a link is a pymavlink
connection string (``udpout:HOST:PORT``, ``udpin:HOST:PORT``, ``tcp:``, ``tcpin:``, or
``px4`` for PX4 SITL's pair).  With a key, MAVLink 2 signing: the vehicle signs what it
sends and pymavlink refuses what is not signed with that key (MAVLink 1 included: it
carries no signature).  W is the ENU tangent plane at a geodetic origin (pymap3d).
pymavlink and pymap3d are imported only here and only when used.
"""

from __future__ import annotations

import hashlib
import math
import os
import threading
from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError

PX4_URLS = ("udpout:127.0.0.1:14540", "udpout:127.0.0.1:14550")
"""``--mavlink px4``: PX4 SITL's offboard-API link (14540) and ground-station link (14550)."""

SYSTEM_ID, COMPONENT_ID = 1, 1

PX4_SITL_ORIGIN = (47.397742, 8.545594, 488.0)
"""PX4 SITL's default home (lat deg, lon deg, alt m): the default geodetic origin of W."""


def require_libraries() -> None:
    """pymavlink and pymap3d, or one clear line on how to get them."""
    import importlib.util
    missing = [name for name in ("pymavlink", "pymap3d") if importlib.util.find_spec(name) is None]
    if missing:
        raise ConfigError(f"--mavlink needs {' and '.join(missing)}: pip install 'aerialmanip[mavlink]'")


def mavutil():
    """pymavlink's mavutil in MAVLink 2 (imported here: the package never needs it)."""
    os.environ["MAVLINK20"] = "1"
    from pymavlink import mavutil as module
    return module


def expand_urls(urls: list[str]) -> list[str]:
    """``px4`` -> PX4 SITL's pair; every other entry must be a pymavlink network string."""
    out: list[str] = []
    for url in urls:
        if url == "px4":
            out.extend(PX4_URLS)
            continue
        scheme, _, rest = url.partition(":")
        if scheme not in ("udpin", "udpout", "udp", "tcp", "tcpin") or ":" not in rest:
            raise ConfigError(f"--mavlink {url!r}: expected px4 or udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT, tcpin:HOST:PORT")
        host, _, port = rest.rpartition(":")
        if not port.isdigit() or int(port) > 65535 or not host:
            raise ConfigError(f"--mavlink {url!r}: bad host or port")
        out.append(url)
    return out


def load_signing_key(path: str | os.PathLike) -> bytes:
    """A MAVLink 2 signing key (32 bytes) from a file: 64 hex digits, or else a passphrase
    (its SHA-256, as MAVProxy's ``signing setup`` makes it)."""
    try:
        text = open(path, "rb").read().strip()
    except OSError as exc:
        raise ConfigError(f"--mavlink-key {path}: {exc.strerror}") from None
    if not text:
        raise ConfigError(f"--mavlink-key {path}: the file is empty")
    try:
        key = bytes.fromhex(text.decode("ascii"))
        if len(key) == 32:
            return key
    except (UnicodeDecodeError, ValueError):
        pass
    return hashlib.sha256(text).digest()


@dataclass(frozen=True)
class GeodeticOrigin:
    """The geodetic point (WGS84 lat, lon in deg; alt in m, reported as AMSL) at W's origin;
    W is the local ENU tangent plane there (pymap3d)."""

    lat_deg: float = PX4_SITL_ORIGIN[0]
    lon_deg: float = PX4_SITL_ORIGIN[1]
    alt_m: float = PX4_SITL_ORIGIN[2]

    def __post_init__(self):
        if not (-90.0 <= self.lat_deg <= 90.0 and -180.0 <= self.lon_deg <= 180.0 and math.isfinite(self.alt_m)):
            raise ConfigError(f"geodetic origin ({self.lat_deg}, {self.lon_deg}, {self.alt_m}): out of range")

    def geodetic(self, p_W: np.ndarray) -> tuple[float, float, float]:
        """(lat deg, lon deg, alt m) of an ENU point p_W (3,) m."""
        import pymap3d
        lat, lon, alt = pymap3d.enu2geodetic(float(p_W[0]), float(p_W[1]), float(p_W[2]), self.lat_deg, self.lon_deg, self.alt_m)
        return float(lat), float(lon), float(alt)

    def enu(self, lat_deg: float, lon_deg: float, alt_m: float) -> np.ndarray:
        """ENU point (3,) m of a geodetic one."""
        import pymap3d
        return np.array(pymap3d.geodetic2enu(lat_deg, lon_deg, alt_m, self.lat_deg, self.lon_deg, self.alt_m), dtype=float)


class Link:
    """One pymavlink connection, with the lock its sends share."""

    def __init__(self, url: str, key: bytes | None):
        self.url = url
        try:
            self.conn = mavutil().mavlink_connection(url, source_system=SYSTEM_ID, source_component=COMPONENT_ID,
                                                   dialect="common", autoreconnect=True)
        except OSError as exc:  # a busy port, an unknown host
            raise ConfigError(f"--mavlink {url}: {exc.strerror or exc}") from None
        scheme, _, peer = url.partition(":")
        if scheme == "udpout" and peer.rpartition(":")[0] in ("127.0.0.1", "localhost"):
            # the first send would bind the socket to 0.0.0.0: the LAN could send the vehicle MAVLink
            self.conn.port.bind(("127.0.0.1", 0))
        self.lock = threading.Lock()
        if key is not None:
            self.set_key(key)

    def set_key(self, key: bytes | None, initial_timestamp: int = 0) -> None:
        """Sign what is sent and refuse what is not signed with ``key`` (32 bytes); None: signing off.
        ``initial_timestamp``: the signing clock's start (10 us units since 2015, MAVLink's; 0: now)."""
        with self.lock:
            if key is None:
                self.conn.disable_signing()
            else:
                self.conn.setup_signing(key, sign_outgoing=True, allow_unsigned_callback=None,
                                        initial_timestamp=initial_timestamp or None)

    def send(self, message) -> None:
        with self.lock:
            try:
                self.conn.mav.send(message)
            except OSError:
                pass  # nobody listening yet (udpout/tcp): telemetry is best effort

    def local_port(self) -> int | None:
        """The port this link receives on (tcpin: its listening socket until a client connects);
        None while a udpout link has not sent yet."""
        sock = getattr(self.conn, "port", None)
        if not hasattr(sock, "getsockname"):
            sock = getattr(self.conn, "listen", None)
        return sock.getsockname()[1] if hasattr(sock, "getsockname") else None

    def close(self) -> None:
        try:
            self.conn.close()
        except OSError:
            pass

