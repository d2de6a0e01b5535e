"""drivers/mavlink_link.pack_next against pymavlink's own MAVLink.send, which writes to a file."""
import io

from pymavlink.dialects.v20 import common as mavlink2

from drivers.mavlink_link import pack_next


def _sender(f=None):
    m = mavlink2.MAVLink(f, srcSystem=1, srcComponent=1)
    m.robust_parsing = True
    return m


def test_frames_are_numbered_as_mavlink_send_numbers_them_and_wrap_at_256():
    f = io.BytesIO()
    theirs, ours = _sender(f), _sender()
    frames = []
    for k in range(300):
        theirs.send(theirs.heartbeat_encode(2, 12, 0, k, 4))
        frames.append(pack_next(ours.heartbeat_encode(2, 12, 0, k, 4), ours))
    assert b"".join(frames) == f.getvalue()              # byte for byte what MAVLink.send wrote
    assert [fr[4] for fr in frames] == [k % 256 for k in range(300)]
    assert ours.seq == 300 % 256 and ours.total_packets_sent == 300


def test_mavutil_counts_no_link_loss_in_our_numbering_and_would_in_the_old_one():
    """pymavlink's mavutil connection (what MAVProxy's link statistics read) receives 600 frames
    over loopback UDP: with our numbering it counts 0 lost; packed without counting (every
    frame number 0, as our nodes sent until 2026-12-16) it counts 255 lost for each frame."""
    import socket
    import time

    from pymavlink import mavutil

    def received_loss(numbered: bool) -> tuple[int, int]:
        conn = mavutil.mavlink_connection("udpin:127.0.0.1:0", source_system=255)
        port = conn.port.getsockname()[1]
        out = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        ours = _sender()
        n, deadline = 0, time.monotonic() + 10
        for k in range(600):
            msg = ours.attitude_encode(k, 0, 0, 0, 0, 0, 0)
            out.sendto(pack_next(msg, ours) if numbered else msg.pack(ours), ("127.0.0.1", port))
            if k % 50 == 49:             # read as they come: a burst of 600 overflows the queue
                while n <= k and time.monotonic() < deadline:
                    if conn.recv_match(type="ATTITUDE", blocking=True, timeout=0.5) is not None:
                        n += 1
        loss = conn.mav_loss
        conn.close()
        out.close()
        return n, loss
    assert received_loss(True) == (600, 0)
    assert received_loss(False) == (600, 599 * 255)


def test_seq_loss_counts_what_is_missing_per_sender_across_the_wrap():
    from drivers.mavlink_link import SeqLoss
    a, b, rx = _sender(), mavlink2.MAVLink(None, srcSystem=1, srcComponent=2), mavlink2.MAVLink(None)
    a_lost = {5, 6, 7, 300, 301, 599}                  # frame indices of sender a that never arrive
    loss, seen = SeqLoss(), 0
    for k in range(600):
        fa = pack_next(a.attitude_encode(k, 0, 0, 0, 0, 0, 0), a)
        fb = pack_next(b.heartbeat_encode(2, 12, 0, 0, 4), b)    # another component, none lost
        for frame in ([] if k in a_lost else [fa]) + [fb]:
            for msg in rx.parse_buffer(frame) or []:
                loss.see(msg)
                seen += 1
    # 599 is the last frame: its loss cannot show before a later one arrives
    assert loss.lost == len(a_lost) - 1 and loss.received == seen == 1200 - len(a_lost)
    again = SeqLoss()
    c = _sender()
    for k in range(1000):
        frame = pack_next(c.attitude_encode(k, 0, 0, 0, 0, 0, 0), c)
        if not 100 <= k < 100 + 300:                    # 300 in a row: more than the byte counts
            for msg in rx.parse_buffer(frame) or []:
                again.see(msg)
    assert again.lost == 300 % 256


def test_raw_bytes_take_no_frame_number():
    from sim_hil.multicopter.faults import RawDatagram
    m = _sender()
    pack_next(m.heartbeat_encode(2, 12, 0, 0, 4), m)
    assert pack_next(RawDatagram(b"\x00garbage"), m) == b"\x00garbage" and m.seq == 1
    assert pack_next(m.heartbeat_encode(2, 12, 0, 0, 4), m)[4] == 1
