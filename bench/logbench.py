"""MCAP writer throughput with the controller's production channels and records: cycles' worth
of records put on the real writer (a separate process) as fast as the queue takes them."""
from __future__ import annotations

import os
import tempfile
import time

from drivers.mcap_read import read_mcap
from drivers.mcap_log import McapLogger
from firmware_py.excavator import Inputs, Outputs
from firmware_py.service import CHANNELS, cycle_records


def writer_throughput(cycles: int = 20_000) -> dict:
    inp = Inputs([0.22, -0.88, -1.09, 0.0], [0.01, -0.02, 0.0, 0.0], [9.1e6, 2.2e6, 5.0e6, 4.1e6, 3.0e6, 1.1e6,
                                                                      12e6, 11e6, 3.9e6],
                 {n: 0 for n in ("ANG_BOOM", "ANG_ARM", "ANG_BUCKET", "ANG_SWING", "PRESS_1", "PRESS_2", "PRESS_3")})
    diag = {"t_run_s": 1.23, "l_ref_m": [1.1, 1.2, 1.3], "l_dot_ref_m_s": [0.01, 0.02, 0.03], "e_m": [1e-3] * 3,
            "u": [0.3, -0.2, 0.1], "s": [0.0] * 3}
    out = Outputs([350.0, 0.0, 420.0, 0.0, 0.0, 300.0], True, 3, 0, diag)
    rx = [(0x0CFF1090 + i, bytes(8), 1, "ok") for i in range(7)]          # as ExcavatorCanHardware.poll keeps them
    tx = [(0x0CFF3080, bytes(8), True, 2), (0x0CFF3180, bytes(8), True, 2)]   # as its write() returns them
    with tempfile.TemporaryDirectory() as d:
        path = os.path.join(d, "w.mcap")
        logger = McapLogger(path, CHANNELS, {}, 0.1, queue_records=cycles + 10)
        t0 = time.perf_counter()
        n = 0
        for k in range(cycles):
            batch = cycle_records(k, inp, out, rx, tx, 1, k, k, k, False)
            n += len(batch)
            logger.log_batch(batch)
        t_put = time.perf_counter() - t0
        res = logger.finish(timeout_s=300)
        wall = time.perf_counter() - t0
        written = res["records_written"]
        back = sum(len(v) for v in read_mcap(path).messages.values())
        size = os.path.getsize(path)
    return {"records": n, "records_written": written, "read_back": back, "dropped": res["records_dropped"],
            "enqueue_s": t_put, "wall_s": wall, "records_per_s": written / wall, "bytes": size}
