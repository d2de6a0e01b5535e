"""The payload tracker steps on the sensors' samples, not on the loop's cycles (PayloadTracker.update's
samples; firmware_py/core.py counts them from the resolver frames' alive counters).

The regression case is real: a clean CI run (2026-12-16) whose controller the VM stalled again and
again, so that its loop found 2 to 5 new sensor samples at once 110 times in 30 s (76 samples slept
through).  Its tracker, stepping once per cycle, reset twice more after it had settled and failed
test_payload_tracked_over_the_bus with P3 12 % off at 23.5 s.  tests/data/payload_stalled_hil_run.json.gz
holds that run's inputs of every RUN cycle as the controller logged them, with the datasheet and the
starting groups it ran with."""
import gzip
import json
from pathlib import Path

import pytest

from firmware_py.ident.gravity import NAMES
from firmware_py.ident.payload import MAX_FILL, PayloadTracker

RUN = json.loads(gzip.open(Path(__file__).parent.parent / "data" / "payload_stalled_hil_run.json.gz", "rt").read())
CHANGE_LATEST_S = 12.2        # the bucket is loaded 12 s into RUN, the event lands within 0.2 s


def _tracker(run=RUN):
    return PayloadTracker(run["machine"], run["groups0"], run["period_s"], run["recursive"], run["pressure_full_scale_pa"])


def _replay(on_samples: bool):
    tr, prev, worst = _tracker(), None, 0.0
    truth = RUN["truth_loaded"]
    for k, row in enumerate(RUN["rows"], start=1):
        idx, q, rate, p = row[0], tuple(row[1:4]), tuple(row[4:7]), tuple(row[7:13])
        n = 1 if (prev is None or not on_samples) else idx - prev
        prev = idx
        tr.update(q, rate, p, n)
        if k * RUN["period_s"] >= CHANGE_LATEST_S + 10.0:      # the 10 s, to the end of the motion
            g = tr.groups()
            worst = max(worst, max(abs(g[n_] - truth[n_]) / abs(truth[n_]) for n_ in NAMES))
    return tr, worst


def test_the_stalled_run_holds_every_group_within_three_percent_on_the_sensors_time_base():
    steps = [b[0] - a[0] for a, b in zip(RUN["rows"], RUN["rows"][1:])]
    assert sum(s - 1 for s in steps if s > 1) > 50             # the fixture is the stalled run (76)
    tr, worst = _replay(on_samples=True)
    assert worst <= 0.03, worst
    assert tr.filled == sum(s - 1 for s in steps if s > 1)


def test_the_same_run_stepped_once_per_cycle_does_not():
    """What the tracker did before: the controller's own log said 4 resets."""
    tr, worst = _replay(on_samples=False)
    assert tr.resets == RUN["logged_resets"] == 4
    assert worst > 0.03, worst


@pytest.fixture()
def reading():
    q0, r0, p0 = (0.30, -1.20, -1.00), (0.02, -0.05, 0.10), (9.0e6, 1.0e6, 3.0e6, 6.0e6, 2.0e6, 1.0e6)
    q1, r1, p1 = (0.31, -1.23, -0.97), (0.05, -0.02, 0.40), (9.6e6, 1.3e6, 2.4e6, 6.9e6, 2.6e6, 0.7e6)
    return (q0, r0, p0), (q1, r1, p1)


def test_samples_slept_through_are_the_straight_line_between_the_readings(reading):
    (q0, r0, p0), (q1, r1, p1) = reading
    a, b = _tracker(), _tracker()
    for tr in (a, b):
        for _ in range(150):                                   # past the filter's warm-up
            tr.update(q0, r0, p0)
    a.update(q1, r1, p1, 3)
    third = lambda x, y, f: tuple(u + f * (v - u) for u, v in zip(x, y))   # noqa: E731
    for f in (1 / 3, 2 / 3):                                   # by hand: 1/3 and 2/3 of the way
        b.update(third(q0, q1, f), third(r0, r1, f), third(p0, p1, f))
    b.update(q1, r1, p1)
    assert a.filled == 2 and b.filled == 0 and a.used == b.used
    assert a.groups() == b.groups() and (a.rls.theta == b.rls.theta).all()


def test_no_new_sample_is_no_step_and_a_long_gap_restarts_the_filters(reading):
    (q0, r0, p0), (q1, r1, p1) = reading
    tr = _tracker()
    for _ in range(150):
        tr.update(q0, r0, p0)
    used, theta = tr.used, tr.rls.theta.copy()
    assert tr.update(q1, r1, p1, 0) and tr.used == used and (tr.rls.theta == theta).all()
    tr.update(q1, r1, p1, MAX_FILL + 2)                        # a gap longer than the fill
    assert tr.filled == 0 and tr.used == used and tr.lp.s1 is not None and tr._since_reset == 1
