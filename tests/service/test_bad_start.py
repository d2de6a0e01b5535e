"""A node asked to start where it cannot is refused at once, with the key or argument named and
what is allowed: exit 2, one line, nothing half-started.  Until 2026-12-16 a log directory that
could not be made ended every node in a Python traceback (exit 1), a read-only one started the
node with a writer that died on its first write, and a negative --duration ran the aerial
controller until its 60 s bring-up limit, and the aerial-only options were ignored on the excavator."""
import os
import subprocess
import sys

import pytest

from tests.conftest import ROOT

BIN = os.path.dirname(sys.executable)
EXC, AER = str(ROOT / "config" / "excavator.yaml"), str(ROOT / "config" / "aerial.yaml")
NODES = {"controller": ["firmware-py", "run", "--config", EXC],
         "aerial controller": ["firmware-py", "run", "--config", AER, "--duration", "1"],
         "simulator": ["sim-hil", "excavator", "--config", EXC],
         "vehicles": ["sim-hil", "multicopter", "--config", AER]}


def _run(argv, *extra):
    return subprocess.run([os.path.join(BIN, argv[0]), *argv[1:], *extra], capture_output=True, text=True,
                          timeout=60)


@pytest.fixture(scope="module")
def read_only_dir(tmp_path_factory):
    if os.geteuid() != 0:
        pytest.skip("mounting a read-only tmpfs needs root")
    d = tmp_path_factory.mktemp("ro")
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "ro,size=64k", "tmpfs", str(d)], capture_output=True, text=True)
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {r.stderr.strip()}")
    yield d
    subprocess.run(["umount", "-l", str(d)])


@pytest.mark.parametrize("node", list(NODES))
def test_a_log_directory_that_cannot_be_made_is_refused_by_name(node):
    r = _run(NODES[node], "--set", "logging.directory=/proc/no-such-dir/logs")
    assert r.returncode == 2, r.stderr[-2000:]
    assert "Traceback" not in r.stderr and "logging.directory" in r.stderr and "/proc/no-such-dir/logs" in r.stderr
    assert "expected a writable directory" in r.stderr


@pytest.mark.parametrize("node", ["controller", "vehicles"])
def test_a_read_only_log_directory_is_refused_by_name(node, read_only_dir):
    r = _run(NODES[node], "--set", f"logging.directory={read_only_dir}")
    assert r.returncode == 2 and "not writable by this process" in r.stderr and str(read_only_dir) in r.stderr, r.stderr[-2000:]
    assert not os.listdir(read_only_dir)


@pytest.mark.parametrize("argv, bad, allowed", [
    (["firmware-py", "run", "--config", AER, "--duration"], "-5", "seconds > 0"),
    (["firmware-py", "run", "--config", AER, "--duration"], "nan", "seconds > 0"),
    (["firmware-py", "run", "--config", AER, "--duration"], "0", "seconds > 0"),
    (["sim-hil", "multicopter", "--duration"], "-1", "seconds >= 0"),
    (["sim-hil", "excavator", "--duration"], "inf", "seconds >= 0"),
    (["sim-hil", "play", "x.mcap", "--rate"], "0", "a speed-up factor > 0"),
])
def test_a_bad_number_on_the_command_line_is_refused_with_what_is_allowed(argv, bad, allowed):
    r = _run(argv, bad)
    assert r.returncode == 2 and f"'{bad}': expected {allowed}" in r.stderr, r.stderr[-2000:]


@pytest.mark.parametrize("flags", [["--duration", "5"], ["--law", "ntsm"], ["--no-dcc"]])
def test_aerial_only_options_on_the_excavator_are_refused_not_ignored(flags):
    """They used to be accepted and ignored: `--duration 5` ran the excavator's whole task."""
    r = _run(NODES["controller"], *flags)
    assert r.returncode == 2 and f"{flags[0]}: only for an aerial configuration" in r.stderr, r.stderr[-2000:]


@pytest.mark.parametrize("node", list(NODES) + ["experiment", "replay"])
def test_a_malformed_override_is_a_usage_error_not_a_traceback(node):
    """`--set` with a value that is not YAML, or with no '=', ended every node in a traceback
    (exit 1) until 2026-12-16."""
    argv = {"experiment": ["firmware-py", "experiment", "aerial-collaborative"],
            "replay": ["firmware-py", "replay", "x.mcap"]}.get(node) or NODES[node]
    for item, allowed in (("controller.boom.zeta=[0.9,", "expected a YAML value"),
                          ("controller.boom.zeta", "expected KEY=VALUE")):
        r = _run(argv, "--set", item)
        assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr[-2000:]
        assert "argument --set" in r.stderr and allowed in r.stderr, r.stderr[-2000:]


def test_play_refuses_directions_it_does_not_know_rather_than_playing_nothing():
    """`--directions up` played 0 frames and exited 0 until 2026-12-17."""
    r = _run(["sim-hil", "play", "x.mcap", "--directions"], "up")
    assert r.returncode == 2 and "--directions 'up': expected rx, tx or rx,tx" in r.stderr, r.stderr[-2000:]
