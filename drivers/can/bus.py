"""Bus factory: socketcan | udp_multicast | virtual, picked by name from configuration.

All adapters offer the same small surface, non-blocking on receive:
  send(frame_id, data) -> bool     recv() -> RawFrame | None     fileno()     close()

udp_multicast is wire-compatible with python-can's interface of that name (same msgpack
datagrams, same group and port, so `cantools monitor -i udp_multicast` sees the traffic),
but it hides two of its quirks:
  * a python-can udp_multicast bus receives its own frames; here sending uses a separate
    socket with its own port, and a socket filter (classic BPF on the UDP source port) drops
    the datagrams from that port in the kernel, so they never wake the loop or cost a
    recvfrom; where the filter cannot be attached they are dropped after recvfrom instead;
  * the default SO_RCVBUF holds ~256 frames; it is raised (SO_RCVBUFFORCE as root);
  * a python-can bus binds its port on every address and takes whatever arrives there: a unicast
    datagram from anywhere on the network to this host's port, or the group's traffic from any
    other machine on the LAN, lands on the bus as a CAN frame.  Here the receiving socket is
    bound to the group address (no unicast reaches it), and a datagram whose source address is
    not one of this host's is dropped and counted (rx_foreign_dropped; Linux itself drops an
    arrival that claims a local source address).
Multicast TTL is 0: datagrams are looped back on this host and never put on a wire.
"""
from __future__ import annotations

import ctypes
import socket
import struct
import time
from dataclasses import dataclass

from drivers.errors import BusInitError
from drivers.socket_drops import next_decade, set_receive_buffer, socket_drops

try:  # python-can's own wire format for udp_multicast
    import msgpack
    from can.interfaces.udp_multicast.utils import pack_message
except ImportError:  # pragma: no cover - the multicast extra is a dependency
    msgpack = pack_message = None


@dataclass(slots=True)
class RawFrame:
    frame_id: int
    data: bytes
    rx_ns: int                # CLOCK_MONOTONIC at receive, ns
    is_extended: bool = True
    is_error: bool = False
    is_remote: bool = False


class BusStats:
    # rx_own_dropped counts own datagrams dropped after recvfrom; own_filter says the kernel
    # drops them first (then they are not counted: they never reach the socket)
    # rx_foreign_dropped: udp_multicast datagrams from another machine (never a frame of this rig)
    # rx_queue_dropped: frames the kernel dropped because this node's receive queue was full (it
    # did not read in time); -1 where the bus cannot tell (python-can's virtual bus, MemoryBus)
    __slots__ = ("tx", "tx_errors", "rx", "rx_own_dropped", "rx_foreign_dropped", "last_foreign_source",
                 "rx_undecodable", "own_filter", "rx_queue_dropped")

    def __init__(self):
        self.tx = self.tx_errors = self.rx = self.rx_own_dropped = self.rx_foreign_dropped = self.rx_undecodable = 0
        self.last_foreign_source = ""          # "address:port" of the latest one
        self.own_filter = False
        self.rx_queue_dropped = -1

    def as_dict(self) -> dict:
        return {k: getattr(self, k) for k in self.__slots__}


class ForeignAlarm:
    """Says so when datagrams from another machine reach the CAN group (they are dropped and
    counted by the bus, never seen as frames): at the 1st, 10th, 100th, ... one, so a flood
    costs a line per decade.  Something on the network is sending to the rig's bus: a
    colleague's replay, a second rig on the same group, or an attack.  Cheap enough to ask
    every cycle (one comparison until the next decade)."""

    counter = "rx_foreign_dropped"

    def __init__(self):
        self.next = 1

    def check(self, stats: BusStats) -> dict | None:
        n = getattr(stats, self.counter)
        if n < self.next:
            return None
        self.next = next_decade(n, self.next)
        return self.alarm(stats, n)

    def alarm(self, stats: BusStats, n: int) -> dict:
        return {"rx_foreign_dropped": n, "last_source": stats.last_foreign_source,
                "text": f"ALARM: {n} datagram(s) from another machine on the CAN group dropped "
                        f"(latest from {stats.last_foreign_source}); something on the network sends to this bus"}

    def poll(self, stats: BusStats, stamp_ns: int, batch: list, log_event) -> None:
        """Each cycle: when an alarm is due, add it to the cycle's log batch and the journal."""
        if getattr(stats, self.counter) >= self.next:
            alarm = self.check(stats)
            batch.append(("/bus/alarm", stamp_ns, alarm))
            log_event("warning", alarm["text"])


class QueueDropAlarm(ForeignAlarm):
    """Says so when the kernel dropped frames because this node's receive queue was full: the
    node did not read its socket in time (a stall, or a flood beyond its buffer), so lost
    sensor frames are its own doing, not the sender's.  At the 1st, 10th, 100th, ... one."""

    counter = "rx_queue_dropped"

    def __init__(self, bus):
        super().__init__()
        self.bus = bus
        self._due_ns = 0

    def alarm(self, stats: BusStats, n: int) -> dict:
        size = getattr(self.bus, "receive_buffer_bytes", 0)
        return {"rx_queue_dropped": n, "receive_buffer_bytes": size,
                "text": f"ALARM: the kernel dropped {n} received frame(s) from this node's full receive queue "
                        f"(SO_RCVBUF {size} bytes): it did not read the bus in time"}

    def poll(self, stats: BusStats, stamp_ns: int, batch: list, log_event) -> None:
        """Reads the socket's drop count once a second (one getsockopt), then as ForeignAlarm."""
        if stamp_ns >= self._due_ns:
            self._due_ns = stamp_ns + 1_000_000_000
            self.bus.update_queue_drops()
            super().poll(stats, stamp_ns, batch, log_event)


def pack_frame(frame_id: int, data: bytes, timestamp: float) -> bytes:
    """The udp_multicast datagram of one extended data frame: what python-can's pack_message
    makes of a can.Message with these fields (same keys, same order; a test holds the two
    byte-identical), without building the Message, which costs more than the packing."""
    fd = len(data) > 8
    return msgpack.packb({"timestamp": timestamp, "arbitration_id": frame_id, "is_extended_id": True,
                          "is_remote_frame": False, "is_error_frame": False, "channel": None, "dlc": len(data),
                          "data": data, "is_fd": fd, "bitrate_switch": fd, "error_state_indicator": False},
                         use_bin_type=True)


SO_ATTACH_FILTER = 26          # <asm-generic/socket.h>; Python's socket module does not name it


def attach_source_port_drop(sock: socket.socket, port: int) -> bool:
    """Attach a classic BPF program to UDP socket `sock` that drops datagrams from UDP source
    `port`.  A UDP socket's filter sees the datagram from its UDP header, so the source port is
    the half word at offset 0.  False where the kernel refuses socket filters."""
    insns = ((0x28, 0, 0, 0),             # ldh [0]           A = source port
             (0x15, 0, 1, port),          # jeq #port, 0, 1
             (0x06, 0, 0, 0),             # ret #0            drop
             (0x06, 0, 0, 0xFFFFFFFF))    # ret #-1           keep all of it
    prog = ctypes.create_string_buffer(b"".join(struct.pack("HBBI", *i) for i in insns))
    try:     # struct sock_fprog {len, filter*}; the kernel copies the program here
        sock.setsockopt(socket.SOL_SOCKET, SO_ATTACH_FILTER, struct.pack("HL", len(insns), ctypes.addressof(prog)))
    except OSError:
        return False
    return True


class UdpMulticastBus:
    def __init__(self, group: str, port: int, receive_buffer_bytes: int, own_filter: bool = True):
        """own_filter: drop own datagrams in the kernel (False: after recvfrom, counted)."""
        if pack_message is None:
            raise BusInitError("udp_multicast needs python-can[multicast] (msgpack)")
        self.stats = BusStats()
        family = socket.AF_INET6 if ":" in group else socket.AF_INET
        self._group = (group, port)
        try:
            rx = socket.socket(family, socket.SOCK_DGRAM)
            rx.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            rx.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEPORT, 1)
            set_receive_buffer(rx, receive_buffer_bytes)
            rx.bind((group, port))     # the group's datagrams only: unicast to this port is not a frame
            gbin = socket.inet_pton(family, group)
            if family == socket.AF_INET:
                rx.setsockopt(socket.IPPROTO_IP, socket.IP_ADD_MEMBERSHIP, gbin + struct.pack("@I", socket.INADDR_ANY))
            else:
                rx.setsockopt(socket.IPPROTO_IPV6, socket.IPV6_JOIN_GROUP, gbin + struct.pack("@I", 0))
            rx.setblocking(False)
            tx = socket.socket(family, socket.SOCK_DGRAM)
            if family == socket.AF_INET:
                tx.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL, 0)
                tx.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_LOOP, 1)
            else:
                tx.setsockopt(socket.IPPROTO_IPV6, socket.IPV6_MULTICAST_HOPS, 0)
                tx.setsockopt(socket.IPPROTO_IPV6, socket.IPV6_MULTICAST_LOOP, 1)
            tx.bind(("", 0))
            tx.setblocking(False)
        except OSError as exc:
            raise BusInitError(f"udp_multicast {group}:{port}: {exc}") from exc
        self._rx, self._tx = rx, tx
        self._sink = self._sink_addr = None        # rehearse()'s loopback socket, made on first use
        self._own_port = tx.getsockname()[1]
        self._source_is_local: dict = {}          # source address -> one of this host's?
        # where the filter cannot be attached, recv() drops them (and counts them)
        self.stats.own_filter = own_filter and attach_source_port_drop(rx, self._own_port)
        self.receive_buffer_bytes = rx.getsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF)

    def fileno(self) -> int:
        return self._rx.fileno()

    def update_queue_drops(self) -> None:
        """stats.rx_queue_dropped from the socket's sk_drops.  The kernel counts what the own-port
        filter drops there too: each datagram this bus sent to the group loops back and is one of
        them, so those are taken off (one still on its way back makes the figure low for a moment,
        never high)."""
        n = socket_drops(self._rx)
        if n is not None:
            self.stats.rx_queue_dropped = max(0, n - (self.stats.tx if self.stats.own_filter else 0))

    def send(self, frame_id: int, data: bytes) -> bool:
        try:
            self._tx.sendto(pack_frame(frame_id, data, time.time()), self._group)
        except OSError:
            self.stats.tx_errors += 1
            return False
        self.stats.tx += 1
        return True

    def send_raw(self, msg) -> bool:
        """Send a python-can Message as is (fault injection: odd lengths, standard ids)."""
        try:
            self._tx.sendto(pack_message(msg), self._group)
        except OSError:
            self.stats.tx_errors += 1
            return False
        self.stats.tx += 1
        return True

    def rehearse(self) -> None:
        """Before a cycle (CycleWaiter prewarm): one datagram packed, sent from the sending socket
        to a private loopback socket of this bus (never to the group), received and parsed, so
        the packing, the kernel's UDP send and receive paths and the parsing are warm when the
        cycle sends its commands (first multicast send after a 10 ms sleep: 40 -> 10 us p50)."""
        if self._sink is None:
            sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            sink.bind(("127.0.0.1", 0))
            sink.setblocking(False)
            self._sink, self._sink_addr = sink, sink.getsockname()
        try:
            self._tx.sendto(pack_frame(0, bytes(8), 0.0), self._sink_addr)
            msgpack.unpackb(self._sink.recv(4096), raw=False)
        except OSError:
            pass                      # a rehearsal: nothing depends on it

    def recv(self) -> RawFrame | None:
        while True:
            try:
                datagram, sender = self._rx.recvfrom(4096)
            except (BlockingIOError, InterruptedError):
                return None
            now = time.monotonic_ns()
            if sender[1] == self._own_port:
                self.stats.rx_own_dropped += 1
                continue
            local = self._source_is_local.get(sender[0])
            if local is None:
                local = self._check_source(sender)
            if not local:
                self.stats.rx_foreign_dropped += 1
                self.stats.last_foreign_source = f"{sender[0]}:{sender[1]}"
                continue
            try:
                # the fields python-can's unpack_message would hand to can.Message, read directly
                # (a datagram without an id or data is garbage here, not an empty frame with id 0)
                m = msgpack.unpackb(datagram, raw=False)
                frame = RawFrame(m["arbitration_id"], bytes(m["data"]), now, m.get("is_extended_id", True),
                                 m.get("is_error_frame", False), m.get("is_remote_frame", False))
            except Exception:  # garbage on the group: count it, keep going
                self.stats.rx_undecodable += 1
                continue
            self.stats.rx += 1
            return frame

    def _check_source(self, sender: tuple) -> bool:
        """Whether a datagram's source address is one of this host's: only then can a socket be
        bound to it.  The answer is kept for the first 64 sources (a flood of forged ones costs
        a bind each, not memory)."""
        family = socket.AF_INET6 if len(sender) == 4 else socket.AF_INET
        try:
            with socket.socket(family, socket.SOCK_DGRAM) as probe:
                probe.bind((sender[0], 0, 0, sender[3]) if family == socket.AF_INET6 else (sender[0], 0))
            local = True
        except OSError:
            local = False
        if len(self._source_is_local) < 64:
            self._source_is_local[sender[0]] = local
        return local

    def close(self) -> None:
        for s in (self._rx, self._tx, self._sink):
            if s is None:
                continue
            try:
                s.close()
            except OSError:
                pass


class PythonCanBus:
    """socketcan and virtual through python-can itself.

    accept_ids (socketcan): install CAN_RAW_FILTER in the kernel so only these 29-bit ids reach
    user space (a busy real bus costs nothing then); error frames pass a separate kernel mask
    and still arrive.  Without it every frame arrives and the receiver counts what it rejects.
    """

    def __init__(self, interface: str, channel: str, accept_ids=None, fd: bool = False,
                 receive_buffer_bytes: int = 0):
        import can
        self.stats = BusStats()
        filters = None
        if accept_ids:
            filters = [{"can_id": i, "can_mask": 0x1FFFFFFF, "extended": True} for i in sorted(accept_ids)]
        self.kernel_filtered = False
        try:
            self._bus = can.Bus(interface=interface, channel=channel, receive_own_messages=False,
                                can_filters=filters, fd=fd)
        except (OSError, can.CanError, ValueError) as exc:
            raise BusInitError(f"{interface} {channel}: {exc}") from exc
        self.kernel_filtered = bool(filters) and bool(getattr(self._bus, "_is_filtered", False))
        # the CAN_RAW queue raised as the udp_multicast one is (bus.receive_buffer_bytes): the
        # default holds ~0.3 s of the simulator's frames, less than a stall of the emulated guest
        sock = getattr(self._bus, "socket", None)
        self.receive_buffer_bytes = 0
        if sock is not None:
            if receive_buffer_bytes:
                set_receive_buffer(sock, receive_buffer_bytes)
            self.receive_buffer_bytes = sock.getsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF)
        self.fd = fd
        self._Message = can.Message
        self._CanError = can.CanError

    def fileno(self) -> int:
        try:
            return self._bus.fileno()
        except (NotImplementedError, AttributeError):
            return -1

    def update_queue_drops(self) -> None:
        """stats.rx_queue_dropped from the CAN_RAW socket's sk_drops: on a raw CAN socket only a
        full receive queue adds to it (the kernel's id filters run before; candump -d reads the
        same count through SO_RXQ_OVFL).  python-can's virtual bus has no socket: stays -1."""
        n = socket_drops(getattr(self._bus, "socket", None))
        if n is not None:
            self.stats.rx_queue_dropped = n

    def send(self, frame_id: int, data: bytes) -> bool:
        fd = len(data) > 8      # a CAN FD frame (with bit-rate switch); 8-byte frames stay classic
        return self.send_raw(self._Message(arbitration_id=frame_id, data=data, is_extended_id=True, is_fd=fd,
                                           bitrate_switch=fd))

    def send_raw(self, msg) -> bool:
        try:
            self._bus.send(msg, timeout=0.0)
        except self._CanError:  # ENOBUFS ("Transmit buffer full"), interface down
            self.stats.tx_errors += 1
            return False
        self.stats.tx += 1
        return True

    def recv(self) -> RawFrame | None:
        try:
            m = self._bus.recv(timeout=0.0)
        except self._CanError:
            self.stats.rx_undecodable += 1
            return None
        if m is None:
            return None
        self.stats.rx += 1
        return RawFrame(m.arbitration_id, bytes(m.data), time.monotonic_ns(), m.is_extended_id,
                        m.is_error_frame, m.is_remote_frame)

    def close(self) -> None:
        self._bus.shutdown()


def open_bus(bus_cfg: dict, accept_ids=None):
    """accept_ids: the ids this node takes or sends (sending ones too, so a foreign sender of our
    own id is still seen); used for kernel filters when bus.kernel_filters is set (socketcan)."""
    kind = bus_cfg["interface"]
    fd = bool(bus_cfg.get("fd", False))
    if kind == "udp_multicast":
        return UdpMulticastBus(bus_cfg["channel"], bus_cfg["port"], bus_cfg["receive_buffer_bytes"],
                               bus_cfg.get("own_filter", True))
    if kind in ("socketcan", "virtual"):
        use = accept_ids if (kind == "socketcan" and bus_cfg.get("kernel_filters")) else None
        return PythonCanBus(kind, bus_cfg["channel"], use, fd, int(bus_cfg.get("receive_buffer_bytes", 0)))
    raise BusInitError(f"bus.interface {kind!r}: expected socketcan, udp_multicast or virtual")


class MemoryBus:
    """One end of an in-process, lossless point-to-point link (lockstep harness).

    Frames are stamped with the harness's clock, not the wall clock, so runs are exact.
    """

    def __init__(self, clock_ns):
        self.stats = BusStats()
        self.peer: MemoryBus | None = None
        self.inbox: list = []
        self._clock_ns = clock_ns

    @staticmethod
    def pair(clock_ns) -> tuple["MemoryBus", "MemoryBus"]:
        a, b = MemoryBus(clock_ns), MemoryBus(clock_ns)
        a.peer, b.peer = b, a
        return a, b

    def fileno(self) -> int:
        return -1

    def update_queue_drops(self) -> None:
        """Lossless: nothing to read (rx_queue_dropped stays -1, unknown, like any bus without one)."""

    def send(self, frame_id: int, data: bytes) -> bool:
        self.peer.inbox.append(RawFrame(frame_id, bytes(data), self._clock_ns()))
        self.stats.tx += 1
        return True

    def send_raw(self, msg) -> bool:
        self.peer.inbox.append(RawFrame(msg.arbitration_id, bytes(msg.data), self._clock_ns(), msg.is_extended_id,
                                        msg.is_error_frame, msg.is_remote_frame))
        self.stats.tx += 1
        return True

    def recv(self) -> RawFrame | None:
        if not self.inbox:
            return None
        self.stats.rx += 1
        return self.inbox.pop(0)

    def close(self) -> None:
        self.inbox.clear()
