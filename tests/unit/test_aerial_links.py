"""The aerial controller's links (firmware_py/aerial/links.py) over real loopback sockets, with a
clock of the test's own: what a stall in the middle of a drain does to the vehicle's clock map.

The client maps the vehicle's clock to its own by the smallest (arrival - vehicle stamp) seen.
Until 2026-12-17 a drain gave every datagram the time it began: a controller stopped in the middle
of one (the loop drains on every datagram, so it often is) then gave what queued meanwhile a time
from before the stall, the map moved by the stall, and every later sample was judged that much
older (a 1.5 s SIGSTOP over the two processes: vehicle 2's samples all capped at 0.2 s old)."""
import socket

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from drivers import aerial_config
from drivers.mavlink_link import pack_next
from firmware_py.aerial.app import AerialApp
from firmware_py.aerial.links import VehicleLinks
from tests.conftest import ROOT

VPORT, CPORT = 24580 + 160, 24540 + 160      # the aerial tests' own range (test_virtual_px4.py)


@pytest.fixture
def rig():
    cfg = aerial_config.load(ROOT / "config" / "aerial.yaml")
    cfg["link"]["vehicle_base_port"], cfg["link"]["client_base_port"] = VPORT, CPORT
    app = AerialApp(aerial_config.load_dict(cfg), signing_timestamp=10**9)
    times: list = []
    links = VehicleLinks(app, cfg["link"], 0.0, lambda *a: None, clock=lambda: times.pop(0))
    vehicle = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    vehicle.bind(("127.0.0.1", VPORT))                 # vehicle 1's address: what the link accepts
    yield app, links, vehicle, times
    vehicle.close()
    links.close()


def _send_positions(vehicle, mav, stamps_ms):
    for ms in stamps_ms:
        m = mav.local_position_ned_encode(ms, 1.0, 2.0, -2.0, 0.0, 0.0, 0.0)
        vehicle.sendto(pack_next(m, mav), ("127.0.0.1", CPORT))


def test_each_datagram_gets_its_own_time_so_a_stall_mid_drain_leaves_the_clock_map(rig):
    app, links, vehicle, times = rig
    mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    client = app.clients[0]
    # in step: each sample read 3 ms after its stamp (the vehicle's clock 100 s behind ours)
    for ms in (1000, 1010, 1020):
        _send_positions(vehicle, mav, [ms])
        times.append(100.0 + ms / 1000 + 0.003)
        links.drain()
    assert client.clock_offset == pytest.approx(100.003)
    # a drain starts (one datagram read at 101.033), the controller is stopped for 1.5 s, and
    # reads the 150 that queued up meanwhile (stamps 1.04 .. 2.53 s) when it runs again
    _send_positions(vehicle, mav, [1030] + list(range(1040, 2540, 10)))
    times.extend([101.033] + [102.540 + 0.0001 * k for k in range(150)])
    links.drain()
    # the map is where it was, and the newest sample (stamp 2.53 s) is 10 ms old at 102.543:
    # with one time for the drain (101.033) the map would have moved 1.5 s back, to 98.503
    assert client.clock_offset == pytest.approx(100.003)
    assert client.sample_age(102.543) == pytest.approx(0.010, abs=1e-6)
    rx = [r for ch, _, r in links.take() if ch == "/mavlink/rx"]
    assert len(rx) == 1 + 3 + 150 and rx[3]["t_s"] == 101.033 and rx[4]["t_s"] == 102.540
    assert [r["seq"] for r in rx] == list(range(len(rx))) and not times     # one time per datagram


def test_a_datagram_from_another_address_is_dropped_unread_and_counted(rig):
    app, links, _, times = rig
    mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as rogue:
        _send_positions(rogue, mav, [1000, 1010])
        times.extend([1.0, 1.1])
        links.drain()
    records = links.take()
    assert app.rx_dropped[0]["foreign_source"] == 2 and app.clients[0].pos is None
    assert [ch for ch, _, _ in records] == ["/aerial/alarm"]         # said at the first, not the second
    assert "not the vehicle's 127.0.0.1:%d" % VPORT in records[0][2]["text"]


def test_the_receive_buffer_is_the_configured_one(rig):
    _, links, _, _ = rig
    assert links.receive_buffer_bytes == 2 * 524288     # config/aerial.yaml's, doubled by the kernel
