"""Every server and UDP endpoint the package opens binds the loopback interface unless asked.

Two independent checks for each: the kernel's socket table (every socket the server's
processes listen or receive on is 127.0.0.1 or ::1), and reachability (a TCP connection
or a datagram to the port through this machine's own LAN address is refused).  Servers:
MeshCat's (HTTP and ZeroMQ), the teleop console's, the MAVLink links (udpin, udpout and
PX4's pair, tcpin) and a local Dask cluster (scheduler, nanny and worker processes).
Linux only: the socket table is /proc/net.
"""

from __future__ import annotations

import contextlib
import ipaddress
import os
import socket
import sys
import time

import pytest

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads the socket table in /proc/net")

TIMEOUT = 60.0  # s, hang guard of every wait here
LOOPBACK = (ipaddress.ip_address("127.0.0.1"), ipaddress.ip_address("::1"))


# -- the socket table ---------------------------------------------------------------------------
def _address(hex_address: str) -> tuple[ipaddress._BaseAddress, int]:
    """(ip, port) of /proc/net's "ADDR:PORT" (ADDR: the kernel's 32-bit words, host order)."""
    address, port = hex_address.split(":")
    raw = bytes.fromhex(address)
    words = b"".join(raw[i:i + 4][::-1] for i in range(0, len(raw), 4))
    ip = ipaddress.ip_address(words)
    if ip.version == 6 and ip.ipv4_mapped is not None:
        ip = ip.ipv4_mapped
    return ip, int(port, 16)


def _socket_inodes(pid: int) -> set[str]:
    inodes = set()
    with contextlib.suppress(FileNotFoundError, PermissionError):
        for fd in os.listdir(f"/proc/{pid}/fd"):
            with contextlib.suppress(FileNotFoundError, PermissionError):
                target = os.readlink(f"/proc/{pid}/fd/{fd}")
                if target.startswith("socket:["):
                    inodes.add(target[8:-1])
    return inodes


def _descendants(pid: int) -> list[int]:
    children = []
    with contextlib.suppress(FileNotFoundError):
        for task in os.listdir(f"/proc/{pid}/task"):
            with contextlib.suppress(FileNotFoundError):
                children += [int(c) for c in open(f"/proc/{pid}/task/{task}/children").read().split()]
    return children + [grandchild for child in children for grandchild in _descendants(child)]


def receiving_sockets(pid: int | None = None) -> set[tuple[str, ipaddress._BaseAddress, int]]:
    """(protocol, ip, port) of every TCP socket listening and every UDP socket bound, of the
    process ``pid`` (default this one) and its descendants."""
    pid = os.getpid() if pid is None else pid
    inodes = set().union(*(_socket_inodes(p) for p in [pid, *_descendants(pid)]))
    found = set()
    for protocol in ("tcp", "tcp6", "udp", "udp6"):
        with contextlib.suppress(FileNotFoundError):
            for line in open(f"/proc/net/{protocol}").read().splitlines()[1:]:
                fields = line.split()
                local, state, inode = fields[1], fields[3], fields[9]
                if inode in inodes and (protocol.startswith("udp") or state == "0A"):  # 0A: LISTEN
                    ip, port = _address(local)
                    if port:
                        found.add((protocol[:3], ip, port))
    return found


def lan_address() -> str | None:
    """This machine's IPv4 address on its default route (no packet sent), or None."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        try:
            probe.connect(("192.0.2.1", 9))  # TEST-NET-1: a route is chosen, nothing is sent
            address = probe.getsockname()[0]
        except OSError:
            return None
    return None if ipaddress.ip_address(address).is_loopback else address


# -- the servers --------------------------------------------------------------------------------
@contextlib.contextmanager
def meshcat_server():
    pytest.importorskip("meshcat")
    from aerialmanip.viz.server import MeshcatServer

    with MeshcatServer() as server:
        yield server, os.getpid()


@contextlib.contextmanager
def console_server(tmp_path):
    pytest.importorskip("websockets")
    import aerialmanip
    from aerialmanip.console.server import ConsoleServer
    from aerialmanip.live.session import LiveSession

    session = LiveSession(record=tmp_path / "rec", quiet=True)
    server = ConsoleServer(session, aerialmanip.load(), port=0, scene=False).start()
    try:
        yield server, os.getpid()
    finally:
        server.stop()


@contextlib.contextmanager
def mavlink_links(urls, tmp_path):
    pytest.importorskip("pymavlink")
    from aerialmanip.live.mavlink import MavlinkFrontEnd
    from aerialmanip.live.session import LiveSession

    session = LiveSession(record=tmp_path / "rec", quiet=True)
    front = MavlinkFrontEnd(session, urls=urls).start()
    session.start()
    try:
        deadline = time.monotonic() + TIMEOUT  # udpout's socket is bound by its first send (telemetry)
        while time.monotonic() < deadline and not all(link.local_port() for link in front.endpoint.links):
            time.sleep(0.05)
        yield front, os.getpid()
    finally:
        front.stop()
        session.stop()


@contextlib.contextmanager
def dask_cluster():
    pytest.importorskip("distributed")
    from aerialmanip.sweep.distributed import connect

    client, cluster = connect("local:1")
    try:
        client.wait_for_workers(1, timeout=TIMEOUT)
        yield cluster, os.getpid()
    finally:
        client.close()
        cluster.close()


def _free_port(kind=socket.SOCK_DGRAM) -> int:
    with socket.socket(socket.AF_INET, kind) as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


SERVERS = {
    "meshcat": lambda tmp_path: meshcat_server(),
    "console": console_server,
    "mavlink udpin": lambda tmp_path: mavlink_links([f"udpin:127.0.0.1:{_free_port()}"], tmp_path),
    "mavlink udpout": lambda tmp_path: mavlink_links([f"udpout:127.0.0.1:{_free_port()}"], tmp_path),
    "mavlink px4": lambda tmp_path: mavlink_links(["px4"], tmp_path),
    "mavlink tcpin": lambda tmp_path: mavlink_links([f"tcpin:127.0.0.1:{_free_port(socket.SOCK_STREAM)}"], tmp_path),
    "dask local cluster": lambda tmp_path: dask_cluster(),
}
CASES = list(SERVERS)  # a udpout link to a loopback peer binds 127.0.0.1 before its first send (it bound 0.0.0.0)


@pytest.mark.parametrize("name", CASES)
def test_every_socket_a_server_receives_on_is_loopback(name, tmp_path):
    before = receiving_sockets()
    with SERVERS[name](tmp_path) as (_, pid):
        opened = receiving_sockets(pid) - before
    assert opened, f"{name}: no listening or bound socket found: the check saw nothing"
    beyond = sorted(f"{protocol} {ip}:{port}" for protocol, ip, port in opened if ip not in LOOPBACK)
    assert not beyond, f"{name} receives beyond loopback on {', '.join(beyond)}"


@pytest.mark.parametrize("name", CASES)
def test_no_server_answers_through_the_lan_address(name, tmp_path):
    lan = lan_address()
    if lan is None:
        pytest.skip("this machine has no non-loopback IPv4 address")
    before = receiving_sockets()
    with SERVERS[name](tmp_path) as (_, pid):
        opened = receiving_sockets(pid) - before
        reached = [f"{protocol} {lan}:{port}" for protocol, _, port in sorted(opened) if _reachable(protocol, lan, port)]
    assert opened, f"{name}: no listening or bound socket found: the check saw nothing"
    assert not reached, f"{name} answers through this machine's LAN address: {', '.join(reached)}"


def _reachable(protocol: str, host: str, port: int) -> bool:
    """A TCP connection accepted, or a datagram not refused (no ICMP port unreachable)."""
    if protocol == "tcp":
        with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
            probe.settimeout(5.0)
            return probe.connect_ex((host, port)) == 0
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.connect((host, port))
        probe.settimeout(0.5)
        try:
            for _ in range(3):  # the ICMP error comes back on the next call
                probe.send(b"\x00")
                time.sleep(0.05)
            probe.recv(1)
        except ConnectionRefusedError:
            return False
        except (socket.timeout, TimeoutError):
            return True  # delivered, no refusal: something is bound there
        return True
