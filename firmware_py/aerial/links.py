"""The aerial controller's links: one UDP socket per vehicle, what it reads and what it logs.

Client i listens on host:client_base_port+i and talks to the vehicle at host:vehicle_base_port+i.
`drain` reads every socket empty: a datagram from anywhere but the vehicle's address is dropped
unread and counted (with signing off it could pose as the vehicle), every other one goes to the
app with its own time of reading and into the log (/mavlink/rx, numbered by `next_seq` in one
sequence with the cycles and what is sent, so replay keeps their interleaving).
"""
from __future__ import annotations

import socket
import time

from drivers.socket_drops import next_decade, set_receive_buffer


class VehicleLinks:
    def __init__(self, app, link_cfg: dict, t0: float, log_event, clock=time.monotonic):
        """Binds the sockets (OSError if it cannot: the caller says so).  clock: the time base of
        t0 (monotonic; a test gives its own)."""
        self.app, self.t0, self.log_event, self.clock = app, t0, log_event, clock
        host = link_cfg["host"]
        self.socks: list = []
        self.peers = [(host, link_cfg["vehicle_base_port"] + i) for i in range(app.n)]
        try:
            for i in range(app.n):
                s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                self.socks.append(s)
                s.bind((host, link_cfg["client_base_port"] + i))
                # room for the telemetry of a stall: a full queue drops the newest samples, not the oldest
                self.receive_buffer_bytes = set_receive_buffer(s, link_cfg["receive_buffer_bytes"])
                s.setblocking(False)
        except OSError:
            self.close()
            raise
        self.seq = 0                       # the next record's number
        self.rx_batch: list = []           # records since the last take()
        self._foreign_due = [1] * app.n    # the next count to alarm at, per vehicle

    def next_seq(self) -> int:
        n = self.seq
        self.seq += 1
        return n

    def take(self) -> list:
        """The records drained since the last call."""
        batch, self.rx_batch = self.rx_batch, []
        return batch

    def send(self, i: int, data: bytes) -> None:
        self.socks[i].sendto(data, self.peers[i])

    def drain(self) -> None:
        app = self.app
        for i, s in enumerate(self.socks):
            while True:
                try:
                    data, source = s.recvfrom(65536)
                except BlockingIOError:
                    break
                # each datagram's own time of reading, never earlier than its arrival: the clock
                # map keeps the smallest (arrival - vehicle stamp), so one time from before a
                # stall in the middle of a drain, given to what was read after it, would shift
                # the vehicle's clock by the stall for two seconds (every sample judged that old)
                now = self.clock() - self.t0
                if source != self.peers[i]:
                    self._foreign(i, source, now)
                    continue
                self.rx_batch.append(("/mavlink/rx", time.monotonic_ns(),
                                      {"seq": self.next_seq(), "t_s": now, "vehicle": i, "data": data.hex()}))
                for m in app.decode(i, data):
                    app.receive(i, m, now)

    def _foreign(self, i: int, source: tuple, now: float) -> None:
        """Not from the vehicle: dropped unread, counted, said at the 1st, 10th, 100th, ..."""
        d = self.app.rx_dropped[i]
        n = d["foreign_source"] = d["foreign_source"] + 1
        if n >= self._foreign_due[i]:
            self._foreign_due[i] = next_decade(n, self._foreign_due[i])
            peer = self.peers[i]
            text = (f"ALARM: vehicle {i + 1}: {n} datagram(s) dropped from {source[0]}:{source[1]}, not the "
                    f"vehicle's {peer[0]}:{peer[1]}: something else sends to this controller's port")
            self.rx_batch.append(("/aerial/alarm", time.monotonic_ns(),
                                  {"t_s": now, "vehicle": i, "kind": "foreign_source", "count": n, "text": text}))
            self.log_event("warning", text)

    def close(self) -> None:
        for s in self.socks:
            s.close()
