"""`python -m sim_hil.warm`: compile the excavator plant's kernels into the on-disk numba cache.

Run on the host before the SocketCAN guest boots: the guest then loads the compiled code instead
of compiling it under TCG emulation, which takes minutes.  Calls each entry point the simulator
uses once, with the argument types it uses; idempotent (a warm cache makes this a fast no-op).
"""
from __future__ import annotations

import time
from pathlib import Path

from drivers import excavator_config
from drivers.jit import CACHE_DIR
from sim_hil.plants import excavator as ex

CONFIG = Path(__file__).resolve().parents[1] / "config" / "excavator.yaml"


def main() -> None:
    t0 = time.perf_counter()
    p = ex.Params.from_config(excavator_config.load(CONFIG))
    x = ex.holding_state(p.geo.inverse(7.6, -1.95, -1.745), p)
    u = [0.0] * 6
    ex.derivatives(x, u, p)
    ex.rk4(x, u, p, 5e-4, 2)
    ex.ground_truth(x, u, p)
    print(f"sim_hil.warm: excavator kernels compiled into {CACHE_DIR} ({time.perf_counter() - t0:.1f} s)")


if __name__ == "__main__":
    main()
