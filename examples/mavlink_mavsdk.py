"""Fly aerialmanip's live vehicle with MAVSDK (pip ``mavsdk`` 4.1, its native asyncio API).

Start the vehicle first, for example::

    aerialmanip teleop --headless --mavlink px4

then run ``python examples/mavlink_mavsdk.py`` (default ``udpin://127.0.0.1:14540``, the
offboard-API port of PX4 SITL), or give another MAVSDK connection URL as the argument.
It waits for health, arms, takes off to 2.5 m, flies north at 1 m/s for 2 s in
Offboard, prints what it measured as one JSON line, and exits: its setpoint stream
stops, and the vehicle's offboard failsafe (COM_OF_LOSS_T) holds position.
"""

import asyncio
import json
import sys
import time

from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.offboard import OffboardAsync, VelocityNedYaw
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync


async def wait_for(predicate, timeout_s: float, period_s: float = 0.05):
    """Poll an async predicate until it is true, or fail after timeout_s."""
    deadline = time.monotonic() + timeout_s
    while not await predicate():
        if time.monotonic() > deadline:
            raise TimeoutError("condition not reached in time")
        await asyncio.sleep(period_s)


async def fly(url: str) -> dict:
    sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    await sdk.add_any_connection(url)
    system = await sdk.first_autopilot(timeout_s=10)
    if system is None:
        raise SystemExit("no autopilot found on " + url)
    telemetry, action, offboard = TelemetryAsync(system), ActionAsync(system), OffboardAsync(system)

    async def healthy():
        health = await telemetry.health()
        return health.is_local_position_ok and health.is_global_position_ok and health.is_home_position_ok and health.is_armable

    await wait_for(healthy, 10)
    await action.arm()
    await action.takeoff()  # MIS_TAKEOFF_ALT: 2.5 m

    async def at_takeoff_altitude():
        return abs((await telemetry.position()).relative_altitude_m - 2.5) < 0.1

    await wait_for(at_takeoff_altitude, 15)
    await asyncio.sleep(0.5)
    altitude = (await telemetry.position()).relative_altitude_m
    start = (await telemetry.position_velocity_ned()).position

    heading = (await telemetry.heading()).heading_deg
    await offboard.set_velocity_ned(VelocityNedYaw(0.0, 0.0, 0.0, heading))
    await offboard.start()
    north_from = time.time()
    await offboard.set_velocity_ned(VelocityNedYaw(1.0, 0.0, 0.0, heading))  # 1 m/s north
    await asyncio.sleep(2.0)
    end = (await telemetry.position_velocity_ned()).position
    north_to = time.time()
    result = {
        "relative_altitude_m": altitude,
        "north_m": end.north_m - start.north_m,
        "east_m": end.east_m - start.east_m,
        "flight_mode": (await telemetry.flight_mode()).name,
        "north_from_unix": north_from,
        "north_to_unix": north_to,
    }
    return result


if __name__ == "__main__":
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    url = args[0] if args else "udpin://127.0.0.1:14540"
    print(json.dumps(asyncio.run(fly(url))), flush=True)
    # Leaving the process ends MAVSDK, and its 20 Hz setpoint stream with it.
