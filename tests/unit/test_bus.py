
import time

import can
import pytest

from drivers.can.bus import MemoryBus, UdpMulticastBus, open_bus

GROUP, PORT = "239.74.163.2", 43117   # a port of its own: tests may run beside a live rig


@pytest.mark.parametrize("in_kernel", [True, False], ids=["socket-filter", "after-recvfrom"])
def test_udp_multicast_drops_own_frames_and_peers_receive_them(in_kernel):
    a = UdpMulticastBus(GROUP, PORT, 1 << 21, own_filter=in_kernel)
    b = UdpMulticastBus(GROUP, PORT, 1 << 21)
    try:
        assert a.receive_buffer_bytes >= 1 << 20       # raised from the ~212 kB default
        for i in range(50):
            assert a.send(0x0CFF1090, bytes([i] * 8))
        got = []
        t0 = time.monotonic()
        while len(got) < 50 and time.monotonic() - t0 < 2.0:
            f = b.recv()
            if f:
                got.append(f)
        assert [f.data[0] for f in got] == list(range(50))
        assert a.stats.own_filter is in_kernel          # Linux takes the filter
        # with the filter the kernel never queues them; without, recv() drops and counts them
        assert a.recv() is None and a.stats.rx_own_dropped == (0 if in_kernel else 50) and a.stats.rx == 0
        # the filter drops only our own port: a peer's frames still reach a, and b's own are dropped
        assert b.send(0x0CFF2098, bytes(8))
        t0 = time.monotonic()
        f = None
        while f is None and time.monotonic() - t0 < 2.0:
            f = a.recv()
        assert f is not None and f.frame_id == 0x0CFF2098 and a.stats.rx == 1
        assert b.stats.own_filter and b.recv() is None and b.stats.rx_own_dropped == 0
    finally:
        a.close()
        b.close()


def test_wire_compatible_with_python_cans_own_udp_multicast():
    ours = UdpMulticastBus(GROUP, PORT, 1 << 20)
    theirs = can.Bus(interface="udp_multicast", channel=GROUP, port=PORT, hop_limit=0)
    try:
        ours.send(0x18FF4080, b"\x01\x02\x03\x04\x05\x06\x07\x08")
        m = theirs.recv(timeout=2.0)
        assert m is not None and m.arbitration_id == 0x18FF4080 and bytes(m.data) == b"\x01\x02\x03\x04\x05\x06\x07\x08"
        theirs.send(can.Message(arbitration_id=0x0CFF2098, data=bytes(8), is_extended_id=True))
        import time
        t0 = time.monotonic()
        f = None
        while f is None and time.monotonic() - t0 < 2.0:
            f = ours.recv()
        assert f is not None and f.frame_id == 0x0CFF2098
    finally:
        ours.close()
        theirs.shutdown()


def test_factory_and_memory_bus():
    bus = open_bus({"interface": "virtual", "channel": "t1"})
    other = can.Bus(interface="virtual", channel="t1")
    try:
        assert bus.send(0x123, b"\x01")
        m = other.recv(timeout=1.0)
        assert m.arbitration_id == 0x123
    finally:
        bus.close()
        other.shutdown()
    clock = {"t": 5}
    a, b = MemoryBus.pair(lambda: clock["t"])
    a.send(1, b"\x00" * 8)
    f = b.recv()
    assert (f.frame_id, f.rx_ns) == (1, 5) and b.recv() is None


def test_datagrams_are_byte_identical_to_python_cans_pack_message():
    """send() packs the datagram itself; python-can's pack_message of the can.Message a
    python-can sender would build must give the same bytes, classic and FD."""
    from can.interfaces.udp_multicast.utils import pack_message
    from drivers.can.bus import pack_frame
    for data in (bytes(range(8)), bytes(range(64)), b""):
        fd = len(data) > 8
        m = can.Message(arbitration_id=0x0CFF1090, data=data, is_extended_id=True, timestamp=1765700000.25,
                        is_fd=fd, bitrate_switch=fd)
        assert pack_frame(0x0CFF1090, data, 1765700000.25) == pack_message(m), len(data)


def test_undecodable_datagrams_are_counted_not_raised():
    import socket
    import time
    import msgpack
    b = UdpMulticastBus(GROUP, PORT + 1, 1 << 20)
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    tx.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL, 0)
    try:
        for junk in (b"\xc1garbage", msgpack.packb(7), msgpack.packb({"dlc": 8}),
                     msgpack.packb({"arbitration_id": 5, "data": b"\x01"})):
            tx.sendto(junk, (GROUP, PORT + 1))
        got, t0 = [], time.monotonic()
        while time.monotonic() - t0 < 1.0 and b.stats.rx_undecodable + len(got) < 4:
            f = b.recv()
            if f:
                got.append(f)
        assert b.stats.rx_undecodable == 3
        assert [(f.frame_id, f.data, f.is_extended) for f in got] == [(5, b"\x01", True)]
    finally:
        tx.close()
        b.close()


def _local_addresses():
    """This host's IPv4 addresses beside loopback (the one a route to an outside address uses)."""
    import socket
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        s.connect(("192.0.2.1", 9))                # TEST-NET-1: no datagram is sent by connect
        return {"127.0.0.1", s.getsockname()[0]}
    except OSError:
        return {"127.0.0.1"}
    finally:
        s.close()


def _raw_udp(src: str, dst: str, sport: int, dport: int, payload: bytes) -> bytes:
    """An IPv4 + UDP datagram with a source address of our choosing and TTL 0 (a multicast with
    TTL 0 is looped back to this host's members and never transmitted)."""
    import socket
    import struct
    udp = struct.pack("!HHHH", sport, dport, 8 + len(payload), 0) + payload      # checksum 0: none (IPv4)
    hdr = struct.pack("!BBHHHBBH4s4s", 0x45, 0, 20 + len(udp), 0, 0, 0, socket.IPPROTO_UDP, 0,
                      socket.inet_aton(src), socket.inet_aton(dst))
    words = struct.unpack("!10H", hdr)
    total = sum(words)
    while total >> 16:
        total = (total & 0xFFFF) + (total >> 16)
    return hdr[:10] + struct.pack("!H", ~total & 0xFFFF) + hdr[12:] + udp


def test_udp_multicast_takes_frames_from_this_host_only():
    """A python-can udp_multicast bus takes a unicast datagram to its port from anywhere, and the
    group's traffic from any machine on the LAN.  Ours takes neither: a well-formed frame sent
    unicast to every address of this host on the bus's port, and one multicast to the group
    from a foreign source address (a raw socket: as a LAN neighbour's would arrive), are not
    frames; the first never reaches the socket, the second is counted.  A local sender's frame
    still arrives, from loopback or from the host's own network address."""
    import os
    import socket
    from can.interfaces.udp_multicast.utils import pack_message
    port = PORT + 7
    bus = UdpMulticastBus(GROUP, port, 1 << 20)
    sender = UdpMulticastBus(GROUP, port, 1 << 20)
    try:
        frame = pack_message(can.Message(arbitration_id=0x0CFF0F80, data=bytes(8), is_extended_id=True))
        for addr in sorted(_local_addresses()):
            with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as u:
                u.sendto(frame, (addr, port))
        forged = 0
        if os.geteuid() == 0:
            with socket.socket(socket.AF_INET, socket.SOCK_RAW, socket.IPPROTO_RAW) as raw:
                raw.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_LOOP, 1)
                raw.sendto(_raw_udp("192.0.2.77", GROUP, 40000, port, frame), (GROUP, 0))
            forged = 1
        sender.send(0x0CFF2098, bytes(8))
        got, t0 = [], time.monotonic()
        while time.monotonic() - t0 < 1.0:
            f = bus.recv()
            if f is not None:
                got.append(f.frame_id)
        assert got == [0x0CFF2098], [hex(i) for i in got]
        assert bus.stats.rx_foreign_dropped == forged and bus.stats.rx == 1, bus.stats.as_dict()
    finally:
        bus.close()
        sender.close()


def test_foreign_datagrams_alarm_once_per_decade():
    """1st, 10th, 100th, 1000th: a flood costs one journal line per decade, and a count that jumps
    past several decades between two cycles raises one alarm, not a burst."""
    from drivers.can.bus import BusStats, ForeignAlarm
    stats, alarm, raised = BusStats(), ForeignAlarm(), []
    for n in (0, 1, 2, 9, 10, 11, 150, 999, 1000, 5000):
        stats.rx_foreign_dropped, stats.last_foreign_source = n, f"192.0.2.9:{n}"
        batch = []
        alarm.poll(stats, n, batch, lambda level, text: raised.append((level, text)))
        if batch:
            assert batch[0][0] == "/bus/alarm" and batch[0][2]["last_source"] == f"192.0.2.9:{n}"
            assert batch[0][2]["rx_foreign_dropped"] == n
    assert [int(t.split()[1]) for _, t in raised] == [1, 10, 150, 1000]
    assert all(level == "warning" for level, _ in raised)


@pytest.mark.parametrize("in_kernel", [True, False], ids=["socket-filter", "after-recvfrom"])
def test_frames_the_kernel_dropped_from_a_full_receive_queue_are_counted_exactly(in_kernel):
    """A receiver that does not read (a stalled node) while a peer sends more than its queue
    holds: the kernel drops the rest and rx_queue_dropped is exactly what never arrived.  The
    sender's own looped-back datagrams, which its socket filter drops and the kernel counts in
    the same sk_drops, are not drops of its own: its figure stays 0 however much it sends."""
    port = PORT + 9
    sender = UdpMulticastBus(GROUP, port, 1 << 21, own_filter=in_kernel)
    stalled = UdpMulticastBus(GROUP, port, 65536)          # holds ~80 datagrams (truesize ~830 bytes)
    try:
        assert sender.stats.rx_queue_dropped == stalled.stats.rx_queue_dropped == -1     # not read yet
        sent = 2000
        for i in range(sent):
            assert sender.send(0x0CFF1090, i.to_bytes(2, "little") * 4)
            if i % 100 == 99:
                time.sleep(0.002)        # the loopback backlog (netdev_max_backlog) is not what is tested
        time.sleep(0.2)
        got = 0
        while stalled.recv() is not None:
            got += 1
        stalled.update_queue_drops()
        sender.update_queue_drops()
        assert 0 < got < sent and stalled.stats.rx_queue_dropped == sent - got, (got, stalled.stats.as_dict())
        assert sender.recv() is None and sender.stats.rx_queue_dropped == 0, sender.stats.as_dict()
        assert sender.stats.rx_own_dropped == (0 if in_kernel else sent)
    finally:
        sender.close()
        stalled.close()


def test_queue_drops_alarm_per_decade_and_reads_the_socket_once_a_second():
    from drivers.can.bus import QueueDropAlarm

    class Bus:
        receive_buffer_bytes = 65536

        def __init__(self):
            from drivers.can.bus import BusStats
            self.stats, self.reads, self.kernel = BusStats(), 0, 0

        def update_queue_drops(self):
            self.reads += 1
            self.stats.rx_queue_dropped = self.kernel

    bus, raised = Bus(), []
    alarm = QueueDropAlarm(bus)
    log = lambda level, text: raised.append((level, text))       # noqa: E731
    for t_ms, kernel in ((0, 0), (10, 5), (1000, 5), (1500, 40), (2000, 40), (3000, 40), (4000, 3000)):
        bus.kernel = kernel
        batch = []
        alarm.poll(bus.stats, t_ms * 1_000_000, batch, log)
        if batch:
            assert batch[0][0] == "/bus/alarm" and batch[0][2]["rx_queue_dropped"] == kernel
            assert batch[0][2]["receive_buffer_bytes"] == 65536
    assert bus.reads == 5                      # at 0, 1000, 2000, 3000, 4000 ms
    assert [int(t.split()[4]) for _, t in raised] == [5, 40, 3000], raised
    assert all(level == "warning" and "did not read the bus in time" in t for level, t in raised)


def test_socket_drops_of_a_plain_udp_socket_nobody_reads():
    """The MAVLink links' sockets (no filter): what did not fit is exactly what never arrived."""
    import socket as so
    from drivers.socket_drops import drops_or_unknown, socket_drops
    rx = so.socket(so.AF_INET, so.SOCK_DGRAM)
    tx = so.socket(so.AF_INET, so.SOCK_DGRAM)
    try:
        rx.setsockopt(so.SOL_SOCKET, so.SO_RCVBUF, 32768)
        rx.bind(("127.0.0.1", 0))
        rx.setblocking(False)
        assert socket_drops(rx) == 0
        for i in range(1000):
            tx.sendto(bytes(40), rx.getsockname())
        got = 0
        while True:
            try:
                rx.recv(100)
            except BlockingIOError:
                break
            got += 1
        assert 0 < got < 1000 and socket_drops(rx) == 1000 - got, (got, socket_drops(rx))
    finally:
        rx.close()
        tx.close()
    assert drops_or_unknown(None) == -1 and socket_drops(rx) is None        # closed: unknown
