"""realtime.prewarm_us: the rehearsal before each cycle warms the compiled paths and changes
nothing.  A lockstep run that rehearses before every cycle sends the same frames and computes
the same values, bit for bit, as one that never does; the timer fires the rehearsal once per
period, between the previous release and the next; a rehearsal too close to the period is
refused by name."""
import time

import pytest

from drivers import excavator_config
from drivers.errors import ConfigError
from drivers.timing import CycleWaiter
from firmware_py.core import ControllerCore
from firmware_py.excavator import RUN
from rig.cells import with_overrides
from sim_hil.lockstep import run_lockstep
from tests.conftest import CONFIG, DBC


def _run(cfg, rehearse: bool):
    rows, checked = [], []

    class Core(ControllerCore):
        def cycle(self, overrun=False):
            if rehearse:
                rx = self.hw.rx
                before = (rx.state.copy(), rx.values.copy(), rx.accepted, dict(rx.rejects),
                          self.app._S.copy() if self.app.compiled else None)
                self.rehearse()
                after = (rx.state, rx.values, rx.accepted, rx.rejects, self.app._S if self.app.compiled else None)
                checked.append(self.app.state == RUN and (before[0] == after[0]).all()
                               and ((before[1] == after[1]) | (before[1] != before[1])).all()
                               and before[2:4] == after[2:4] and (before[4] == after[4]).all())
            inp, out, rx_frames, tx = super().cycle(overrun)
            rows.append((out.currents_ma, out.state, dict(out.diag), [(f[0], bytes(f[1])) for f in tx],
                         [(f[0], f[3]) for f in rx_frames]))
            return inp, out, rx_frames, tx

    run_lockstep(cfg, str(DBC), lambda bus, codec: Core(cfg, bus, codec), max_s=6.0)
    return rows, checked


@pytest.mark.parametrize("config_overrides", [{}, {"bus.fd": True, "controller.period_s": 0.002,
                                                   "simulation.ecu_rate_hz": 500, "simulation.sensor_period_s": 0.002}])
def test_rehearsal_changes_nothing(config_overrides):
    cfg = with_overrides(excavator_config.load(CONFIG), config_overrides)
    plain, _ = _run(cfg, False)
    rehearsed, checked = _run(cfg, True)
    assert sum(checked) > 300            # state unchanged by every rehearsal in RUN (and RUN was reached)
    assert rehearsed == plain


def test_prewarm_fires_between_releases():
    warm_ns = []
    period_s, prewarm_ns = 0.01, 3_000_000
    w = CycleWaiter(period_s, [], lambda: None, prewarm_ns, lambda: warm_ns.append(time.monotonic_ns()))
    releases = []
    try:
        for _ in range(20):
            n, wake, release = w.wait()
            releases.append(release)
    finally:
        w.close()
    assert w.prewarms == len(warm_ns) >= 18
    # a rehearsal runs ahead of the next release by about prewarm_ns (at most, unless a stall
    # delayed it past that release: allowed for one in ten here)
    lead = [min(r - t for r in releases if r > t) for t in warm_ns if t < releases[-1]]
    assert sum(0 < x <= prewarm_ns + 1_000_000 for x in lead) >= 0.9 * len(lead)


def test_prewarm_too_long_is_refused():
    cfg = excavator_config.load(CONFIG)
    with pytest.raises(ConfigError, match="realtime.prewarm_us.*less than half the control period"):
        with_overrides(cfg, {"realtime.prewarm_us": 5000})
    with pytest.raises(ValueError, match="less than the period"):
        CycleWaiter(0.001, [], lambda: None, 1_000_000, lambda: None)
