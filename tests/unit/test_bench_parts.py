"""The benchmarks' measuring code, run small: `make bench` is never part of `make test`, so a change
to the controller's interfaces could otherwise break it unseen (the MCAP writer bench once stopped
a 30-minute run at its last part).  Only what each part produces is checked here; its figures
belong to `make bench`."""
from pathlib import Path

import pytest

from bench.costs import aerial_costs, excavator_cycle_costs
from bench.logbench import writer_throughput


def test_the_log_bench_writes_and_reads_back_every_record():
    r = writer_throughput(300)
    assert r["records"] > 300 and r["records_written"] == r["records"] == r["read_back"] and r["dropped"] == 0


@pytest.mark.parametrize("compiled", [True, False])
def test_the_cycle_cost_bench_times_every_part_of_the_excavator_cycle(compiled):
    parts = excavator_cycle_costs(max_s=6.0, overrides={"controller.compiled_step": compiled})
    split = {"decode", "checks"} if not compiled else set()
    assert set(parts) == {"receive", "inputs", "control law", "encode + send", "log enqueue", "compute",
                          "whole cycle"} | split
    assert all(p["n"] > 50 and 0.0 < p["p50_us"] <= p["p99_us"] <= p["max_us"] for p in parts.values()), parts
    # compute is the first four parts of each cycle together, the whole cycle all five
    first4 = sum(parts[k]["p50_us"] for k in ("receive", "inputs", "control law", "encode + send"))
    assert parts["compute"]["p50_us"] <= parts["whole cycle"]["p50_us"] and parts["compute"]["p50_us"] <= 1.5 * first4


def test_the_cycle_cost_bench_times_the_cycles_before_the_run():
    from firmware_py.excavator import READY
    parts = excavator_cycle_costs(max_s=4.0, overrides={"controller.ready_hold_s": 2.0}, state=READY)
    # 2 s of READY at 100 Hz; the state step alone is far cheaper than the cycle's I/O around it
    assert 150 <= parts["control law"]["n"] <= 201 and parts["compute"]["n"] == parts["control law"]["n"], parts
    assert parts["control law"]["p50_us"] < parts["compute"]["p50_us"]


def test_the_aerial_cost_bench_runs_two_vehicles():
    r = aerial_costs(2, duration_s=2.0)
    assert r["vehicles"] == 2 and r["cycles"] > 50 and r["cycle_p50_us"] > 0.0


def test_bad_bench_options_are_refused_before_anything_runs():
    """`bench loop --duration-s -5` started the whole loop bench until 2026-12-17."""
    import subprocess
    import sys
    root = Path(__file__).resolve().parents[2]
    for args, said in ((["bench", "loop", "--duration-s", "-5"], "'-5': expected seconds > 0"),
                       (["bench", "loop", "--matrix-s", "0"], "'0': expected seconds > 0"),
                       (["bench", "loop", "--loop-rates", "100,250"], "expected a comma list of 100, 500, 1000"),
                       (["bench.soak", "--duration-s", "0"], "'0': expected seconds > 0"),
                       (["bench.soak", "--sensor-timeout-cycles", "5000"], "expected 0 (the configured) or 1..1000")):
        out = subprocess.run([sys.executable, "-m", *args], cwd=root, capture_output=True, text=True, timeout=60)
        assert out.returncode == 2 and said in out.stderr, (args, out.stderr[-500:])
