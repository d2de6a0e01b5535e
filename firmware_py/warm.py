"""`python -m firmware_py.warm`: compile the controller's RUN step (firmware_py/control/run_step.py),
its receiver and its encoder (drivers/can/fast_receiver.py, fast_encoder.py) into the on-disk
numba cache, as `python -m sim_hil.warm` does for the plant: run on the host
before the SocketCAN guest boots, so the guest's controller loads compiled code instead of
compiling it under TCG emulation.  One call with the argument types the controller uses;
idempotent (a warm cache makes it a fast no-op)."""
from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from drivers import excavator_config
from drivers.can import fast_encoder, fast_receiver
from drivers.jit import CACHE_DIR
from firmware_py.control import run_step as rs
from firmware_py.excavator import ExcavatorController

CONFIG = Path(__file__).resolve().parents[1] / "config" / "excavator.yaml"


def main() -> None:
    t0 = time.perf_counter()
    cfg = excavator_config.load(CONFIG)
    app = ExcavatorController(cfg)
    t = cfg["trajectory"]
    q = app.geo.inverse(t["start_tip_m"][0], t["start_tip_m"][1], math.radians(t["bucket_attitude_deg"]))
    X = np.zeros(rs.N_X)
    X[rs.X_Q:rs.X_Q + 3] = q
    rs.run_step(app._P, app._S.copy(), app._T, app._O, X, np.empty(rs.N_Y))
    fast_receiver.load()
    fast_encoder.load()
    print(f"firmware_py.warm: the RUN step, the receiver and the encoder compiled into {CACHE_DIR} ({time.perf_counter() - t0:.1f} s)")


if __name__ == "__main__":
    main()
