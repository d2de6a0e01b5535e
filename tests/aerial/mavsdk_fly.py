"""Run by test_mavsdk.py in its own process: MAVSDK (the native v4 binding from PyPI) connects to
one virtual vehicle, waits for health OK, arms, starts offboard on a position setpoint, and
prints what it saw as JSON."""
import asyncio
import json
import sys

from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action.action import ActionAsync
from mavsdk.asyncio.plugins.offboard.offboard import OffboardAsync
from mavsdk.asyncio.plugins.telemetry.telemetry import TelemetryAsync
from mavsdk.plugins.offboard import PositionNedYaw
from mavsdk.plugins.telemetry import FlightMode


async def fly(port: int, down_m: float) -> dict:
    sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    await sdk.add_any_connection(f"udpin://127.0.0.1:{port}")
    system = await sdk.first_autopilot(10.0)
    out = {"connected": system is not None}
    if system is None:
        return out
    out["system_id"] = await system.get_system_id()
    tel, act, off = TelemetryAsync(system), ActionAsync(system), OffboardAsync(system)
    health = None
    for _ in range(20):
        health = await tel.health()
        if health.is_armable and health.is_local_position_ok:
            break
        await asyncio.sleep(0.25)
    out["health_ok"] = bool(health.is_armable and health.is_local_position_ok)
    await act.arm()
    out["armed"] = True
    await off.set_position_ned(PositionNedYaw(0.0, 0.0, down_m, 0.0))
    await off.start()
    await asyncio.sleep(6.0)
    out["flight_mode"] = FlightMode(int(await tel.flight_mode())).name
    pv = await tel.position_velocity_ned()
    out["position_ned_m"] = [pv.position.north_m, pv.position.east_m, pv.position.down_m]
    await off.stop()
    await asyncio.sleep(1.5)      # the heartbeat (1 Hz) shows the new mode
    out["flight_mode_after_stop"] = FlightMode(int(await tel.flight_mode())).name
    return out


if __name__ == "__main__":
    result = asyncio.run(asyncio.wait_for(fly(int(sys.argv[1]), float(sys.argv[2])), 45))
    print("RESULT " + json.dumps(result), flush=True)
