"""`firmware-py check-config`: a configuration loaded and checked exactly as `firmware-py run`
would load it (the same loaders, the --set overrides, the DBC for the excavator), with nothing
opened: no bus, no log, no real-time settings.  For an operator before `systemctl reload` or a
start, and for `make install-service` before it replaces anything (like `nginx -t`)."""
from __future__ import annotations

from pathlib import Path

from drivers.errors import ConfigError


def config_kind(path: str | Path) -> str | None:
    """"aerial" (the file describes vehicles), "excavator" (a machine), or None when it is
    neither or cannot be read (the loader then says what is wrong with it)."""
    from drivers.config import read_yaml
    try:
        raw = read_yaml(path)
    except Exception:
        return None
    if not isinstance(raw, dict):
        return None
    return "aerial" if "vehicles" in raw else "excavator" if "machine" in raw else None


def is_aerial(path: str | Path) -> bool:
    return config_kind(path) == "aerial"


def wrong_kind(path: str | Path, want: str) -> str | None:
    """Why the file at path is not a configuration for `want` ("excavator" or "aerial"), or None."""
    kind = config_kind(path)
    if kind is None or kind == want:
        return None
    shipped = "config/aerial.yaml" if want == "aerial" else "config/excavator.yaml"
    return f"{path} is an {kind} configuration; this needs an {want} one (such as {shipped})"


def check_file(config_path: str | Path, overrides: dict, dbc_path: str | None = None, bus_names=None) -> str:
    """One line saying what the file configures; ConfigError naming the key (or the DBC) when
    `run` would refuse it.  bus_names(cfg): the DBC messages the controller uses, each of which
    must be in the DBC."""
    if is_aerial(config_path):
        from drivers import aerial_config
        cfg = aerial_config.load_with(config_path, overrides)
        link = cfg["link"]
        signing = "signed" if link["signing_key_hex"] or link["signing_key_file"] else "unsigned"
        return (f"{config_path}: aerial, {len(cfg['vehicles'])} vehicles, link {link['host']} ({signing}), "
                f"loop {1.0 / cfg['controller']['period_s']:g} Hz")
    from drivers.can.codec import Codec
    from drivers.process import _default_dbc, load_config
    cfg = load_config(str(config_path), overrides)
    dbc = dbc_path or _default_dbc(str(config_path))
    try:
        codec = Codec(dbc)
    except (OSError, ValueError) as exc:       # cantools' parse errors are ValueErrors
        raise ConfigError("--dbc", dbc, f"a DBC file of this message set ({exc})") from None
    names = list(bus_names(cfg)) if bus_names else []
    missing = [n for n in names if n not in codec.by_name]
    if missing:
        raise ConfigError("--dbc", dbc, f"a DBC with the messages the controller uses (missing: {', '.join(missing)})")
    c, bus = cfg["controller"], cfg["bus"]
    return (f"{config_path}: excavator, law {c['law']}, {1.0 / c['period_s']:g} Hz, bus {bus['interface']} "
            f"{bus['channel']}, DBC {dbc} ({len(codec.by_name)} messages)")
