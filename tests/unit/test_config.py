import pytest

from drivers import excavator_config
from drivers.config import parse_yaml, set_path
from drivers.errors import ConfigError


def test_shipped_configs_load(base_cfg):
    assert base_cfg["bus"]["interface"] == "udp_multicast"
    assert base_cfg["machine"]["swing"]["inertia_kg_m2"] == 3.0e4     # '3.0e4' read as a float


def test_out_of_range_names_key_value_and_range(base_cfg):
    bad = set_path(base_cfg, "controller.boom.zeta", -1.0)
    with pytest.raises(ConfigError) as err:
        excavator_config.check(bad)
    assert err.value.key == "controller.boom.zeta"
    assert "-1.0" in str(err.value) and "[0.1, 5.0]" in str(err.value)


def test_unknown_and_missing_keys(base_cfg):
    bad = dict(base_cfg, bus=dict(base_cfg["bus"], bitrate=500000))
    with pytest.raises(ConfigError, match="bus.bitrate.*no such key"):
        excavator_config.check(bad)
    bad = dict(base_cfg)
    del bad["logging"]
    with pytest.raises(ConfigError, match="'logging'.*required"):
        excavator_config.check(bad)


def test_named_overlay_sections_may_be_absent_but_not_misspelt(base_cfg):
    # an operator's file from before plant_variants / machines / protocols existed still loads,
    # offering none; every other key stays required, and a misspelt section is still refused
    old = {k: v for k, v in base_cfg.items() if k not in ("plant_variants", "machines", "protocols")}
    loaded = excavator_config.check(old)
    assert loaded["plant_variants"] == loaded["machines"] == loaded["protocols"] == {}
    assert loaded["controller"] == base_cfg["controller"]
    # asked for by name, a set the file does not define says so
    from rig.experiment import with_protocol
    with pytest.raises(ConfigError, match=r"'--protocol' = 'paper_compensators'.*under protocols.*it defines none"):
        with_protocol(loaded, "paper_compensators")
    with pytest.raises(ConfigError, match="'protocol'.*no such key.*protocols"):
        excavator_config.check(dict(old, protocol={}))
    with pytest.raises(ConfigError, match="'digging'.*required"):
        excavator_config.check({k: v for k, v in old.items() if k != "digging"})


def test_choice_and_cross_field_rules(base_cfg):
    with pytest.raises(ConfigError, match="socketcan, udp_multicast, virtual"):
        excavator_config.check(set_path(base_cfg, "bus.interface", "serial"))
    with pytest.raises(ConfigError, match="ecu_rate_hz"):
        excavator_config.check(set_path(base_cfg, "simulation.ecu_rate_hz", 300))


def test_bad_file(tmp_path):
    p = tmp_path / "x.yaml"
    p.write_text("bus: [unclosed")
    with pytest.raises(ConfigError, match="valid YAML"):
        excavator_config.load(p)
    with pytest.raises(ConfigError, match="existing YAML file"):
        excavator_config.load(tmp_path / "missing.yaml")


def test_yaml_floats():
    assert parse_yaml("a: 2.5e-4")["a"] == 2.5e-4 and parse_yaml("a: 1e6")["a"] == 1e6


def test_machines_change_plant_and_valve_datasheet_only(base_cfg):
    # a machine may not retune the paper laws: the key and what is allowed are named
    bad = set_path(base_cfg, "machines.open_centre", {"controller.boom.zeta": 0.5})
    with pytest.raises(ConfigError, match=r"machines.open_centre.*controller.boom.zeta.*controller.load_ff"):
        excavator_config.check(bad)
    # a value out of range inside a machine names the machine and the key
    bad = set_path(base_cfg, "machines.open_centre", {"controller.load_ff.open_centre.bypass_closed_frac.arm.extend": 1.5})
    with pytest.raises(ConfigError, match=r"machines.open_centre: controller.load_ff.open_centre.bypass_closed_frac.arm.extend"):
        excavator_config.check(bad)
    assert base_cfg["machines"]["open_centre"]["controller.load_ff.open_centre.enabled"] is True


def test_protocols_change_controller_keys_only(base_cfg):
    # a protocol runs the three laws on the same plant and task: a plant key, or the law itself, is refused
    for key, value in (("hydraulics.pump.q_max_m3_s", 3.0e-3), ("controller.law", "tdc"), ("trajectory.incline_deg", 5.0)):
        bad = set_path(base_cfg, "protocols.paper_compensators", {key: value})
        with pytest.raises(ConfigError, match=rf"protocols.paper_compensators.*{key}.*keys of the controller"):
            excavator_config.check(bad)
    # a value out of range inside a protocol names the protocol and the key
    bad = set_path(base_cfg, "protocols.paper_compensators", {"controller.load_ff.mode": "feedback"})
    with pytest.raises(ConfigError, match=r"protocols.paper_compensators: controller.load_ff.mode"):
        excavator_config.check(bad)


# A key given twice in one mapping: YAML loaders keep the last one silently.  Until 2026-12-16 a
# second `controller:` block appended to a file replaced the whole first one and a gain pasted
# twice loaded its second value, without a word.
def test_a_key_given_twice_is_refused_with_its_path_and_both_lines(tmp_path):
    p = tmp_path / "dup.yaml"
    p.write_text("bus:\n  interface: virtual\ncontroller:\n  boom:\n    zeta: 0.9\n    omega: 3.0\n    zeta: 1.2\n")
    with pytest.raises(ConfigError) as err:
        excavator_config.load(p)
    assert err.value.key == f"{p}: controller.boom.zeta"
    assert "line 7" in str(err.value) and "already at line 5" in str(err.value)
    with pytest.raises(ConfigError, match=r"z\[1\]\.k.*already at line 3"):
        parse_yaml_file(tmp_path, "z:\n  - {k: 1}\n  - {k: 1, k: 2}\n")
    with pytest.raises(ConfigError, match=r": controller' .*line 3.*already at line 1"):
        parse_yaml_file(tmp_path, "controller: {a: 1}\nbus: {b: 2}\ncontroller: {a: 3}\n")


def parse_yaml_file(tmp_path, text):
    from drivers.config import read_yaml
    p = tmp_path / "t.yaml"
    p.write_text(text)
    return read_yaml(p)


def test_merge_keys_may_still_be_overridden_and_the_same_key_in_two_mappings_is_fine(tmp_path):
    got = parse_yaml_file(tmp_path, "x: &A {p: 1, q: 2}\ny:\n  <<: *A\n  p: 5\nz: {p: 7}\n")
    assert got == {"x": {"p": 1, "q": 2}, "y": {"p": 5, "q": 2}, "z": {"p": 7}}


def test_a_reload_of_a_file_with_a_key_given_twice_is_refused_and_the_running_configuration_stays(tmp_path, base_cfg):
    from firmware_py.service import reload_config
    from tests.conftest import ROOT
    p = tmp_path / "rig.yaml"
    p.write_text(f"base: {ROOT / 'config' / 'excavator.yaml'}\ncontroller:\n  boom:\n    zeta: 0.9\n    zeta: 1.2\n")
    new, why = reload_config(base_cfg, str(p), {})
    assert new is None and "controller.boom.zeta" in why and "already at line 4" in why, why


@pytest.mark.parametrize("item, named, allowed", [
    ("a=[1,", "--set a", "a YAML value"),
    ("novalue", "--set", "KEY=VALUE"),
    ("=3", "--set", "KEY=VALUE"),
    ("controller={a: 1, a: 2}", "--set controller", "given already"),
])
def test_a_malformed_override_is_a_usage_error_that_names_it(item, named, allowed):
    import argparse

    from drivers.config import override_arg, parse_overrides
    with pytest.raises(ConfigError) as err:
        parse_overrides([item])
    assert err.value.key == named and allowed in str(err.value)
    with pytest.raises(argparse.ArgumentTypeError, match=allowed.replace("[", r"\[")):
        override_arg(item)
    assert override_arg("bus.channel=vcan0") == "bus.channel=vcan0"


def test_a_config_error_survives_pickling_so_a_worker_process_can_report_it():
    # a refusal raised in a grid worker crossed back as "ConfigError.__init__() missing 2 required
    # positional arguments" and broke the whole process pool (until 2026-12-17)
    import pickle
    err = pickle.loads(pickle.dumps(ConfigError("trajectory.incline_deg", 95.0, "a number in [-60.0, 60.0]")))
    assert (err.key, err.value, err.allowed) == ("trajectory.incline_deg", 95.0, "a number in [-60.0, 60.0]")
    assert str(err) == "config key 'trajectory.incline_deg' = 95.0: expected a number in [-60.0, 60.0]"


def test_an_output_path_is_made_ready_or_refused_before_the_work(tmp_path):
    from drivers.config import output_path
    assert output_path("--out", str(tmp_path / "a" / "b" / "x.yaml")) and (tmp_path / "a" / "b").is_dir()
    assert output_path("--out", str(tmp_path / "rep"), folder=True) and (tmp_path / "rep").is_dir()
    assert sorted(p.name for p in (tmp_path / "rep").iterdir()) == []          # the probe file is gone
    (tmp_path / "f").write_text("")
    with pytest.raises(ConfigError, match=r"'--out'.*a path in a folder \(.*/f is a file\)"):
        output_path("--out", str(tmp_path / "f" / "x.yaml"))
    with pytest.raises(ConfigError, match=r"'--plot'.*a file path, not a folder"):
        output_path("--plot", str(tmp_path / "rep"))


def test_a_number_list_option_is_read_or_refused_by_name():
    from drivers.config import number_list
    assert number_list("--inclines", "-30,0, 30", "degrees") == (-30.0, 0.0, 30.0)
    assert number_list("--phases", "0.002,", "seconds") == (0.002,)     # a trailing comma is no entry
    for text in ("", ",", "abc", "1,two"):
        with pytest.raises(ConfigError, match=f"'--inclines' = '{text}': expected a comma list of degrees"):
            number_list("--inclines", text, "degrees")


def test_a_name_list_option_is_read_or_refused_by_name():
    from drivers.config import name_list
    assert name_list("--controllers", "tdc, tdcsa_iss", ("tdc", "tdcsa_pdss", "tdcsa_iss")) == ("tdc", "tdcsa_iss")
    for text, bad in (("tdc,lqr", "lqr"), ("", ""), (",", ",")):
        with pytest.raises(ConfigError, match=f"'--controllers' = '{bad}': expected a comma list of tdc, tdcsa_pdss"):
            name_list("--controllers", text, ("tdc", "tdcsa_pdss", "tdcsa_iss"))
