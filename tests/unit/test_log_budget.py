"""A long run's log cut into parts, and the log directory kept under a total (drivers/mcap_log.py).

A daemon held safe after an unclean restart stays up until an operator comes and logs ~62 kB/s
the whole time (5.4 GB a day into /var/log; measured 2026-12-16).  Every part must be a whole MCAP file that the mcap
library reads on its own, with every channel and the run's metadata; together the parts hold
every record once, in order.  The budget deletes the oldest run logs first, never a file that is
not a run log, and never what a live writer holds, its own or another process's in the same
directory: the part being written and the run's first part (the simulator and the controller
share logs/; the controller's budget deleted the live simulator's first part until 2026-12-16)."""
import json
import os
import time

import pytest
from mcap.reader import make_reader

from drivers.mcap_log import McapLogger, enforce_budget, json_schema, part_path

CHANNELS = {"/x": json_schema({"k": "integer", "pad": "string"}, "X"), "/y": json_schema({"k": "integer"}, "Y")}
META = {"config": {"resolved": {"a": 1}, "path": "cfg.yaml"}}


def _read(path):
    with open(path, "rb") as f:
        r = make_reader(f)
        summary = r.get_summary()
        msgs = [(ch.topic, m.log_time, m.data) for _, ch, m in r.iter_messages(log_time_order=False)]
        meta = {m.name: dict(m.metadata) for m in r.iter_metadata()}
    return summary, msgs, meta


def _log_in_parts(tmp_path, records=4000, max_file_bytes=60_000, keep_total_bytes=0):
    path = str(tmp_path / "20261216T120000Z_firmware_1.mcap")
    log = McapLogger(path, CHANNELS, META, flush_period_s=0.01, max_file_bytes=max_file_bytes,
                     keep_total_bytes=keep_total_bytes)
    rnd = os.urandom(records * 16).hex()            # incompressible padding: the file really grows
    for k in range(records):
        log.log_batch([("/x", k, {"k": k, "pad": rnd[32 * k:32 * k + 32]})])
        if k % 200 == 0:
            time.sleep(0.015)                        # let flushes (and so cuts) happen along the way
    return path, log.finish({"note": "end"})


def test_a_long_log_is_cut_into_whole_mcap_files_that_hold_every_record_once(tmp_path):
    path, res = _log_in_parts(tmp_path)
    parts = res["parts"]
    assert res["records_written"] == 4000 and not res["writer_error"] and len(parts) >= 3, res
    assert parts[0] == path and parts[1] == part_path(path, 2) == path[:-5] + ".part2.mcap"
    seen = []
    for n, p in enumerate(parts, 1):
        summary, msgs, meta = _read(p)
        assert summary is not None and {c.topic for c in summary.channels.values()} == {"/x", "/y"}, p
        assert meta["config"]["path"] == "cfg.yaml"                       # self-describing
        assert meta["log_part"]["part"] == str(n) and meta["log_part"]["first"] == os.path.basename(path)
        assert meta["log_part"]["previous"] == (os.path.basename(parts[n - 2]) if n > 1 else "")
        if n < len(parts):
            assert "run_summary" not in meta and os.path.basename(parts[n]) in meta["log_part_end"]["next"]
            assert os.path.getsize(p) < 60_000 + 40_000       # cut at the first flush past the size
        seen += [t for topic, t, _ in msgs]
    assert seen == list(range(4000))
    last = _read(parts[-1])[2]["run_summary"]          # only in the last part
    assert json.loads(last["note"]) == "end" and json.loads(last["parts"]) == [os.path.basename(p) for p in parts]


def test_without_a_size_the_log_stays_one_file(tmp_path):
    path, res = _log_in_parts(tmp_path, records=500, max_file_bytes=0)
    assert res["parts"] == [path] and "log_part" not in _read(path)[2]


def _file(d, name, size, age_s):
    p = d / name
    p.write_bytes(b"\0" * size)
    t = time.time() - age_s
    os.utime(p, (t, t))
    return p


def test_the_budget_deletes_the_oldest_run_logs_first_and_nothing_else(tmp_path):
    old = _file(tmp_path, "20261201T000000Z_sim_5.mcap", 40_000, 300)
    older_part = _file(tmp_path, "20261201T000000Z_firmware_6.part2.mcap", 40_000, 400)
    mid = _file(tmp_path, "20261210T000000Z_firmware_7.mcap", 40_000, 200)
    new = _file(tmp_path, "20261215T000000Z_firmware_8.mcap", 40_000, 100)
    mine = _file(tmp_path, "20261216T000000Z_firmware_9.mcap", 40_000, 500)      # oldest, but being written
    keep = [_file(tmp_path, "notes.mcap", 90_000, 1000), _file(tmp_path, "gravity_identified.yaml", 90_000, 1000)]
    deleted, left = enforce_budget(str(tmp_path), 100_000, str(mine))
    # 200 kB of run logs, 100 kB allowed: the three oldest but the one being written go
    assert sorted(deleted) == sorted(str(p) for p in (older_part, old, mid)) and left == 80_000
    assert mine.exists() and new.exists() and all(p.exists() for p in keep)
    assert enforce_budget(str(tmp_path), 0, str(mine)) == ([], 0) and new.exists()          # 0: keep all


def test_a_run_that_outgrows_the_budget_deletes_middle_parts_and_keeps_every_runs_start_and_end(tmp_path, capfd):
    """An older run in three parts beside a live run that outgrows the budget: what goes is the
    middle parts, the older run's and then the live run's own, oldest first; the older run's first
    and last part (its start and configuration, its end and summary: a crashed run's last moments)
    and the live run's first and current part stay."""
    old = [_file(tmp_path, f"20261201T000000Z_firmware_5{sfx}.mcap", 30_000, age)
           for sfx, age in (("", 1200), (".part2", 1100), (".part3", 1000))]
    path, res = _log_in_parts(tmp_path, records=6000, max_file_bytes=60_000, keep_total_bytes=150_000)
    assert str(old[1]) in res["deleted"] and not old[1].exists()
    assert old[0].exists() and old[2].exists(), res["deleted"]
    err = capfd.readouterr().err                 # the writer's journal lines
    assert f"<5>mcap-writer: logging.keep_total_mb 0.15: deleted run logs (middle parts first, then the oldest) {old[1].name}" in err, err
    assert f"<6>mcap-writer: log continues in {res['parts'][1]}" in err
    left = [p for p in res["parts"] if os.path.exists(p)]
    # the current part and the first (the run's start) stay; the middle parts went, oldest first
    assert res["parts"][-1] in left and res["parts"][0] in left and len(left) < len(res["parts"]), res
    assert left == res["parts"][:1] + res["parts"][len(res["parts"]) - len(left) + 1:]
    assert set(res["deleted"]) == {str(old[1])} | (set(res["parts"]) - set(left))
    assert sum(os.path.getsize(p) for p in left[:-1]) + 60_000 <= 150_000
    # what is left is still whole and in order
    times = [t for p in left for _, t, _ in _read(p)[1]]
    assert times == sorted(times) and times[0] == 0 and times[-1] == 5999


def test_middle_parts_go_before_any_runs_first_or_last_part(tmp_path):
    """Run A (older, four parts) and run B (newer, three parts), nothing live: the budget takes
    A's and B's middle parts, oldest first, before the oldest first or last part of either."""
    a = [_file(tmp_path, f"20261201T000000Z_firmware_1{sfx}.mcap", 10_000, age)
         for sfx, age in (("", 900), (".part2", 800), (".part3", 700), (".part4", 600))]
    b = [_file(tmp_path, f"20261202T000000Z_sim_2{sfx}.mcap", 10_000, age)
         for sfx, age in (("", 500), (".part2", 400), (".part3", 300))]
    deleted, left = enforce_budget(str(tmp_path), 45_000, "")
    assert deleted == [str(a[1]), str(a[2]), str(b[1])] and left == 40_000, (deleted, left)
    deleted, left = enforce_budget(str(tmp_path), 25_000, "")
    assert deleted == [str(a[0]), str(a[3])] and left == 20_000      # then whole files, oldest first
    assert b[0].exists() and b[2].exists()


def _fill(log, first, n):
    rnd = os.urandom(n * 16).hex()
    for k in range(n):
        log.log_batch([("/x", first + k, {"k": first + k, "pad": rnd[32 * k:32 * k + 32]})])
        if k % 200 == 0:
            time.sleep(0.015)


def test_a_budget_never_deletes_what_another_live_run_in_the_directory_holds(tmp_path, capfd):
    """The simulator's log beside the controller's: the controller's budget, at its start and
    at each of its parts, must leave the live simulator's first and current parts alone, and may
    take them once the simulator has finished."""
    from drivers.mcap_read import read_mcap
    sim = McapLogger(str(tmp_path / "20261216T120000Z_sim_1.mcap"), CHANNELS, META, flush_period_s=0.01,
                     max_file_bytes=60_000)
    _fill(sim, 0, 4000)                    # ~190 kB in three parts or more, nothing deletes them yet
    # the simulator's writer must have cut its second part before the controller's budget first
    # looks (under load it lags the records queued): a closed middle part is then there to take
    deadline = time.monotonic() + 20
    while not (tmp_path / "20261216T120000Z_sim_1.part3.mcap").exists() and time.monotonic() < deadline:
        time.sleep(0.05)
    ctrl = McapLogger(str(tmp_path / "20261216T120001Z_firmware_2.mcap"), CHANNELS, META, flush_period_s=0.01,
                      max_file_bytes=60_000, keep_total_bytes=130_000)
    try:
        _fill(ctrl, 0, 2000)               # the controller's own parts, each a budget pass
        _fill(sim, 4000, 2000)
    finally:                               # a live writer outlives a failed test (pytest's exit waits on it)
        # the controller first: every one of its budget passes (they lag the records queued, by
        # seconds under load) then ran while the simulator was live
        mid = ctrl.finish()
        res_sim = sim.finish({"note": "sim"})
    sim_parts = res_sim["parts"]
    assert len(sim_parts) >= 4 and not res_sim["writer_error"], res_sim
    gone = set(mid["deleted"])
    assert sim_parts[0] not in gone and sim_parts[0] in res_sim["parts"] and os.path.exists(sim_parts[0])
    # what went of the simulator's while it lived were its closed middle parts
    assert gone <= set(sim_parts[1:-1]) | set(mid["parts"][1:-1]), (gone, sim_parts)
    err = capfd.readouterr().err
    assert "held by live runs (their first and current parts), never deleted" in err, err
    # the simulator's run still has its start and its end; the reader names the gap between
    assert gone & set(sim_parts), (gone, sim_parts)
    log = read_mcap(sim_parts[0])
    assert [t for t, _ in log.topic("/x")][0] == 0 and not log.complete and "missing" in log.warning
    summary, msgs, meta = _read(sim_parts[-1])     # its last part may hold no record, only the end
    assert json.loads(meta["run_summary"]["note"]) == "sim" and [t for t, _ in log.topic("/x")][-1] == 5999
    # once the simulator is done, the next run's budget may take its files, oldest first
    nxt = McapLogger(str(tmp_path / "20261216T120002Z_firmware_3.mcap"), CHANNELS, META, flush_period_s=0.01,
                     max_file_bytes=60_000, keep_total_bytes=130_000)
    res = nxt.finish()
    assert sim_parts[0] in res["deleted"], res


def test_a_writer_killed_with_its_run_leaves_files_a_budget_can_delete(tmp_path):
    """The locks die with the writer: a crashed run's files are old files like any other."""
    log = McapLogger(str(tmp_path / "20261216T120000Z_firmware_1.mcap"), CHANNELS, META, flush_period_s=0.01,
                     max_file_bytes=60_000)
    try:
        _fill(log, 0, 3500)                # three parts or more
        time.sleep(0.2)
        held = sorted(os.listdir(tmp_path))
        assert enforce_budget(str(tmp_path), 1, "")[0] != [], held     # the middle parts are free...
        held = sorted(p for p in os.listdir(tmp_path) if p.endswith(".mcap"))
        assert len(held) == 2, held                                    # ...the first and current are not
    finally:
        log._proc.kill()
        log._proc.join(5)
    deleted, left = enforce_budget(str(tmp_path), 1, "")
    assert sorted(os.path.basename(d) for d in deleted) == held and left == 0
    log.finish(timeout_s=1)


@pytest.mark.parametrize("key, bad", [("logging.max_file_mb", -1), ("logging.keep_total_mb", "lots"),
                                      ("logging.keep_total_mb", 300)])
def test_a_bad_budget_is_refused_by_name(base_cfg, key, bad):
    """300 MB with the default 256 MB parts: the budget could never hold a live run's first and
    current part."""
    from drivers import excavator_config
    from drivers.config import set_path
    from drivers.errors import ConfigError
    with pytest.raises(ConfigError) as err:
        excavator_config.check(set_path(base_cfg, key, bad))
    assert err.value.key == key
    assert excavator_config.check(set_path(base_cfg, "logging.keep_total_mb", 512))["logging"]["keep_total_mb"] == 512


def test_the_aerial_side_refuses_a_budget_too_small_for_its_parts():
    from drivers import aerial_config
    from drivers.errors import ConfigError
    from tests.conftest import ROOT
    with pytest.raises(ConfigError, match=r"at least 2 x logging.max_file_mb \(20\)") as err:
        aerial_config.load_with(ROOT / "config" / "aerial.yaml",
                                {"logging.max_file_mb": 10, "logging.keep_total_mb": 15})
    assert err.value.key == "logging.keep_total_mb"


def test_the_reader_reads_a_run_in_parts_whole_and_says_when_a_part_is_gone(tmp_path):
    from drivers.mcap_read import read_mcap
    path, res = _log_in_parts(tmp_path)
    whole = read_mcap(path)
    assert whole.parts == res["parts"] and whole.complete and not whole.warning
    assert [t for t, _ in whole.topic("/x")] == list(range(4000))
    assert whole.metadata["run_summary"]["note"] == "end" and whole.metadata["config"]["path"] == "cfg.yaml"
    assert len(read_mcap(path, follow_parts=False).topic("/x")) < 4000
    (tmp_path / "small").mkdir()
    path, res = _log_in_parts(tmp_path / "small", max_file_bytes=25_000)
    parts = res["parts"]
    assert len(parts) >= 5, parts
    gone_times = {t for t, _ in read_mcap(parts[2], follow_parts=False).topic("/x")}
    os.unlink(parts[2])
    cut = read_mcap(path)
    # the gap is named, and the reading goes on with the part after it, to the run's end
    assert not cut.complete and cut.missing_parts == [parts[2]], cut.warning
    assert f"{parts[2]}: the next part of the run is missing" in cut.warning and f"read on from {parts[3]}" in cut.warning
    assert cut.parts == parts[:2] + parts[3:] and cut.metadata["run_summary"]["note"] == "end"
    times = [t for t, _ in cut.topic("/x")]
    assert times == sorted(set(range(4000)) - gone_times) and gone_times and times[-1] == 3999
    # the span nothing is known of: from the last record before the gap to the first after it
    assert cut.unlogged_ns == [(min(gone_times) - 1, max(gone_times) + 1)] and whole.unlogged_ns == []
    # two in a row
    gone_times |= {t for t, _ in read_mcap(parts[3], follow_parts=False).topic("/x")}
    os.unlink(parts[3])
    cut = read_mcap(path)
    assert cut.missing_parts == [parts[2], parts[3]] and cut.parts == parts[:2] + parts[4:]
    assert "2 parts of the run are missing" in cut.warning and cut.metadata["run_summary"]["note"] == "end"
    assert cut.unlogged_ns == [(min(gone_times) - 1, max(gone_times) + 1)]
    # nothing after the gap: said, and what is there still read
    for q in parts[4:]:
        os.unlink(q)
    cut = read_mcap(path)
    assert cut.parts == parts[:2] and cut.missing_parts == [parts[2]] and "read on" not in cut.warning
    assert "run_summary" not in cut.metadata and cut.topic("/x")[0][0] == 0


def test_an_aerial_recording_from_before_the_budget_keys_still_replays():
    """Its recorded configuration lacks logging.max_file_mb and keep_total_mb; replay refused it
    ('a value is required') until upgrade_recorded filled them in."""
    from drivers import aerial_config
    from firmware_py.aerial.replay import upgrade_recorded
    from tests.conftest import ROOT
    old = aerial_config.load(ROOT / "config" / "aerial.yaml")
    for key in ("max_file_mb", "keep_total_mb"):
        del old["logging"][key]
    with pytest.raises(Exception, match="max_file_mb"):
        aerial_config.load_dict(json.loads(json.dumps(old)))
    del old["link"]["signing_key_file"]                      # older still
    cfg = aerial_config.load_dict(upgrade_recorded(old))
    assert cfg["logging"]["max_file_mb"] == 0.0 and cfg["link"]["signing_key_file"] == ""
