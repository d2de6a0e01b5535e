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
