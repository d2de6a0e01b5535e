"""`make install-service` refuses, before it writes anything, a configuration the service would
refuse at its next start: the operator's kept file (an upgrade whose schema requires a key the
file lacks) or an install-time --set out of range.  The refusal names the file and the key."""
import os

import yaml

from drivers.config import read_yaml
from rig.install_service import ROOT, check_configs, main

SHIPPED = ROOT / "config" / "excavator.yaml"


def _install(tmp_path, *extra):
    args = ["--prefix", str(tmp_path / "opt"), "--etc", str(tmp_path / "etc"),
            "--unit-dir", str(tmp_path / "unit"), "--no-reload", *extra]
    return main(args)


def _kept(tmp_path, name, raw) -> bytes:
    etc = tmp_path / "etc"
    etc.mkdir(exist_ok=True)
    (etc / name).write_text(yaml.safe_dump(raw, sort_keys=False))
    return (etc / name).read_bytes()


def test_a_kept_configuration_this_version_refuses_stops_the_install_before_anything_is_written(tmp_path, capsys):
    raw = read_yaml(SHIPPED)
    del raw["controller"]["boom"]["zeta"]          # as a file from before a required key was added
    before = _kept(tmp_path, "excavator.yaml", raw)
    assert _install(tmp_path) == 2
    err = capsys.readouterr().err
    assert str(tmp_path / "etc" / "excavator.yaml") in err and "operator's" in err, err
    assert "'controller.boom.zeta'" in err and "a value is required" in err and "Nothing was installed" in err, err
    assert not (tmp_path / "opt").exists() and not (tmp_path / "unit").exists()
    assert (tmp_path / "etc" / "excavator.yaml").read_bytes() == before
    assert sorted(os.listdir(tmp_path / "etc")) == ["excavator.yaml"]      # no DBC copied either


def test_an_install_set_out_of_range_is_refused_by_key_and_range(tmp_path, capsys):
    assert _install(tmp_path, "--set", "controller.boom.zeta=-1") == 2
    err = capsys.readouterr().err
    assert f"{SHIPPED} (this checkout's)" in err and "'controller.boom.zeta' = -1" in err and "[0.1, 5.0]" in err, err
    assert not (tmp_path / "opt").exists() and not (tmp_path / "etc").exists()


def test_a_kept_file_from_before_the_named_overlay_sections_still_loads(tmp_path):
    # plant_variants, machines and protocols only offer options chosen by name: absent, none is offered
    raw = read_yaml(SHIPPED)
    for section in ("plant_variants", "machines", "protocols"):
        del raw[section]
    _kept(tmp_path, "excavator.yaml", raw)
    checked = check_configs(tmp_path / "etc", ["bus.port=43100"])
    assert checked[0] == (tmp_path / "etc" / "excavator.yaml", True)
    assert checked[1] == (ROOT / "config" / "aerial.yaml", False)


def test_a_kept_aerial_key_in_the_file_that_the_unit_also_gives_as_a_credential_is_refused(tmp_path, capsys):
    # the unit passes link.signing_key_file=mavlink-key; a file that also holds the key itself
    # would make the aerial service refuse to start (one source for the key)
    raw = read_yaml(ROOT / "config" / "aerial.yaml")
    raw["link"]["signing_key_hex"] = "ab" * 32
    _kept(tmp_path, "aerial.yaml", raw)
    key = tmp_path / "etc" / "mavlink.key"
    key.write_text("cd" * 32)
    key.chmod(0o600)
    assert _install(tmp_path) == 2
    err = capsys.readouterr().err
    assert str(tmp_path / "etc" / "aerial.yaml") in err and "link.signing_key_file" in err, err
    assert "one source for the key" in err and not (tmp_path / "opt").exists(), err
