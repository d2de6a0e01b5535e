"""`firmware-py check-config`: the configuration loaded as `run` loads it, with nothing opened."""
import os
import subprocess
import sys

import cantools
import yaml

from drivers.config import read_yaml
from tests.conftest import CONFIG, DBC, ROOT

EXE = os.path.join(os.path.dirname(sys.executable), "firmware-py")


def _check(*args):
    return subprocess.run([EXE, "check-config", *args], capture_output=True, text=True, timeout=60)


def test_the_shipped_configurations_pass_and_say_what_they_configure(tmp_path):
    out = _check("--set", f"logging.directory={tmp_path / 'never'}")
    assert out.returncode == 0, out.stderr
    assert out.stdout.startswith("OK: ") and "law tdcsa_iss, 100 Hz" in out.stdout and "(15 messages)" in out.stdout
    assert not (tmp_path / "never").exists()                    # no log opened
    # a SocketCAN rig file passes on this host, which has no CAN at all: no bus is opened
    vcan = _check("--config", str(ROOT / "config" / "rig-vcan.yaml"))
    assert vcan.returncode == 0 and "bus socketcan vcan0" in vcan.stdout, vcan.stderr
    aerial = _check("--config", str(ROOT / "config" / "aerial.yaml"))
    assert aerial.returncode == 0 and "aerial, 2 vehicles, link 127.0.0.1 (unsigned), loop 50 Hz" in aerial.stdout


def test_what_run_would_refuse_is_refused_with_the_key_and_what_is_allowed(tmp_path):
    out = _check("--set", "controller.boom.zeta=9")
    assert out.returncode == 2 and "'controller.boom.zeta' = 9: expected a number in [0.1, 5.0]" in out.stderr
    raw = read_yaml(CONFIG)
    del raw["bus"]["port"]
    (tmp_path / "old.yaml").write_text(yaml.safe_dump(raw))
    out = _check("--config", str(tmp_path / "old.yaml"), "--dbc", str(DBC))
    assert out.returncode == 2 and "'bus.port' = '<missing>': expected a value is required" in out.stderr, out.stderr
    raw = read_yaml(ROOT / "config" / "aerial.yaml")
    raw["link"]["host"] = "192.168.1.20"
    (tmp_path / "aerial.yaml").write_text(yaml.safe_dump(raw))
    out = _check("--config", str(tmp_path / "aerial.yaml"))
    assert out.returncode == 2 and "'link.host' = '192.168.1.20': expected a loopback address while signing is off" in out.stderr


def test_a_dbc_without_a_message_the_controller_uses_is_refused_by_name(tmp_path):
    db = cantools.database.load_file(str(DBC))
    db.messages[:] = [m for m in db.messages if m.name != "CTRL_HB"]
    db.refresh()
    short = tmp_path / "short.dbc"
    short.write_text(db.as_dbc_string())
    out = _check("--dbc", str(short))
    assert out.returncode == 2 and "missing: CTRL_HB)" in out.stderr, out.stderr
    out = _check("--dbc", str(tmp_path / "none.dbc"))
    assert out.returncode == 2 and "'--dbc'" in out.stderr and "No such file" in out.stderr, out.stderr


def test_the_demo_refuses_a_bad_override_or_an_aerial_file_once_without_starting_anything():
    out = subprocess.run([EXE, "demo", "--set", "controller.law=foo"], capture_output=True, text=True, timeout=60)
    assert out.returncode == 2 and "'controller.law' = 'foo': expected one of tdc" in out.stderr, out.stderr
    assert "Traceback" not in out.stderr and "sim-hil" not in out.stderr        # the simulator was not started
    out = subprocess.run([EXE, "demo", "--config", str(ROOT / "config" / "aerial.yaml")], capture_output=True,
                         text=True, timeout=60)
    assert out.returncode == 2 and "is an aerial configuration; the demo runs the excavator" in out.stderr


def test_a_configuration_of_the_other_kind_is_refused_by_what_it_is():
    sim = os.path.join(os.path.dirname(sys.executable), "sim-hil")
    for cmd, cfg, said in (("excavator", "aerial.yaml", "is an aerial configuration; this needs an excavator one"),
                           ("multicopter", "excavator.yaml", "is an excavator configuration; this needs an aerial one")):
        out = subprocess.run([sim, cmd, "--config", str(ROOT / "config" / cfg)], capture_output=True, text=True,
                             timeout=60)
        assert out.returncode == 2 and said in out.stderr, out.stderr


def test_an_unknown_section_is_named_without_its_whole_contents(tmp_path):
    # a section pasted from the other kind of file: its key, not pages of its values
    raw = read_yaml(CONFIG)
    raw["airframe"] = read_yaml(ROOT / "config" / "aerial.yaml")["airframe"]
    (tmp_path / "mixed.yaml").write_text(yaml.safe_dump(raw))
    out = _check("--config", str(tmp_path / "mixed.yaml"), "--dbc", str(DBC))
    assert out.returncode == 2 and "'airframe' = '<a mapping of 8 keys>': expected no such key" in out.stderr, out.stderr
