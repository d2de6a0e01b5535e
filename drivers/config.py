"""YAML configuration with a schema: every error names the key, the value and what is allowed.

The schema is a nested dict whose leaves are `Spec`s.  Unknown keys are refused too, so a
typo never silently falls back to a default, and so is a key given twice in one mapping (named
with both lines), which plain YAML loading resolves silently to the last.
"""
from __future__ import annotations

import copy
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import re

import yaml

from drivers.errors import ConfigError


class DuplicateKey(yaml.YAMLError):
    def __init__(self, path: str, line: int, first_line: int):
        super().__init__(f"key {path!r} at line {line} was given already at line {first_line}")
        self.path, self.line, self.first_line = path, line, first_line


class _Loader(getattr(yaml, "CSafeLoader", yaml.SafeLoader)):
    """SafeLoader that also reads '3.0e4' as a float (YAML 1.1 insists on '3.0e+4').  libyaml's
    parser where PyYAML has it: 5.5 against 40.6 ms for config/excavator.yaml, the same values."""


def _refuse_duplicates(node, path: str, seen_nodes: set) -> None:
    """A key given twice in one mapping: YAML loaders keep the last one silently, so a gain pasted
    twice, or a second `controller:` block that replaces the whole first one, would load."""
    if id(node) in seen_nodes:
        return
    seen_nodes.add(id(node))
    if isinstance(node, yaml.MappingNode):
        lines = {}
        for key_node, value in node.value:
            if key_node.tag == "tag:yaml.org,2002:merge":
                _refuse_duplicates(value, path, seen_nodes)     # '<<' merged keys may be overridden
                continue
            key = key_node.value if isinstance(key_node, yaml.ScalarNode) else "<complex key>"
            dotted = f"{path}.{key}" if path else str(key)
            line = key_node.start_mark.line + 1
            if isinstance(key_node, yaml.ScalarNode) and key in lines:
                raise DuplicateKey(dotted, line, lines[key])
            lines[key] = line
            _refuse_duplicates(value, dotted, seen_nodes)
    elif isinstance(node, yaml.SequenceNode):
        for i, item in enumerate(node.value):
            _refuse_duplicates(item, f"{path}[{i}]", seen_nodes)


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?(?:[eE][-+]?[0-9]+)$|^[-+]?\.[0-9_]+(?:[eE][-+]?[0-9]+)?$"
               r"|^[-+]?[0-9][0-9_]*\.[0-9_]*$|^[-+]?\.(?:inf|Inf|INF)$|^\.(?:nan|NaN|NAN)$"),
    list("-+0123456789."),
)


def parse_yaml(text: str):
    loader = _Loader(text)
    try:
        node = loader.get_single_node()
        if node is None:
            return None
        _refuse_duplicates(node, "", set())
        return loader.construct_document(node)
    finally:
        loader.dispose()


@dataclass(frozen=True)
class Num:
    lo: float = -math.inf
    hi: float = math.inf
    integer: bool = False

    def check(self, key: str, value: Any) -> Any:
        kind = "an integer" if self.integer else "a number"
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(key, value, f"{kind} in [{self.lo}, {self.hi}]")
        if self.integer and not isinstance(value, int):
            raise ConfigError(key, value, f"{kind} in [{self.lo}, {self.hi}]")
        if not math.isfinite(value) or not self.lo <= value <= self.hi:
            raise ConfigError(key, value, f"{kind} in [{self.lo}, {self.hi}]")
        return int(value) if self.integer else float(value)


@dataclass(frozen=True)
class Vec:
    n: int
    lo: float = -math.inf
    hi: float = math.inf

    def check(self, key: str, value: Any) -> Any:
        if not isinstance(value, (list, tuple)) or len(value) != self.n:
            raise ConfigError(key, value, f"a list of {self.n} numbers in [{self.lo}, {self.hi}]")
        return [Num(self.lo, self.hi).check(f"{key}[{i}]", v) for i, v in enumerate(value)]


@dataclass(frozen=True)
class Choice:
    options: tuple

    def check(self, key: str, value: Any) -> Any:
        if value not in self.options:
            raise ConfigError(key, value, "one of " + ", ".join(map(str, self.options)))
        return value


@dataclass(frozen=True)
class Bool:
    def check(self, key: str, value: Any) -> Any:
        if not isinstance(value, bool):
            raise ConfigError(key, value, "true or false")
        return value


@dataclass(frozen=True)
class Text:
    def check(self, key: str, value: Any) -> Any:
        if not isinstance(value, str) or not value:
            raise ConfigError(key, value, "a non-empty string")
        return value


@dataclass(frozen=True)
class Overrides:
    """A mapping of names to sets of dotted-key overrides (`{name: {a.b.c: value}}`); whether the
    keys exist and the values are allowed is checked against the whole schema by the caller.

    absent_is_empty: a file without the section has no named sets (rather than being refused).
    Such a section only offers options (`--plant-variant NAME`...), none of which runs unless
    asked for by name, so an operator's file kept from before the section existed still loads
    after an upgrade; a misspelt section name is still refused as an unknown key."""
    absent_is_empty: bool = False

    def check(self, key: str, value: Any) -> Any:
        if not isinstance(value, dict):
            raise ConfigError(key, value, "a mapping of names to {dotted.key: value} mappings")
        for name, ov in value.items():
            if not isinstance(name, str) or not isinstance(ov, dict) or not ov:
                raise ConfigError(f"{key}.{name}", ov, "a non-empty mapping of dotted keys to values")
            for k in ov:
                if not isinstance(k, str) or "." not in k:
                    raise ConfigError(f"{key}.{name}", k, "dotted keys such as machine.links.bucket.mass_kg")
        return copy.deepcopy(value)


def output_path(option: str, path: str, folder: bool = False) -> str:
    """An output named on the command line, made ready before the work it records is done (an
    identification or a grid that ran for minutes, then died on a path it cannot write, lost it):
    its folder (the path itself when folder) is created if needed and must be writable; else a
    ConfigError naming the option and the path."""
    import os
    where = path if folder else (os.path.dirname(path) or ".")
    if os.path.exists(where) and not os.path.isdir(where):
        raise ConfigError(option, path, f"a path in a folder ({where} is a file)")
    try:
        os.makedirs(where, exist_ok=True)
    except OSError as exc:
        raise ConfigError(option, path, f"a path whose folder can be made ({where}: {exc.strerror})") from None
    if not folder and os.path.isdir(path):
        raise ConfigError(option, path, "a file path, not a folder")
    import tempfile
    try:        # a file made and removed again: access() says yes to root even where nothing can be made
        with tempfile.TemporaryFile(dir=where):
            pass
    except OSError as exc:
        raise ConfigError(option, path, f"a path this user can write (no file can be made in {where}: {exc.strerror})") from None
    return path


def named_set(option: str, name: str, sets: dict, section: str, also: str = "") -> dict:
    """The overrides of the set `name` from an Overrides section ("" -> none); an unknown name is
    a ConfigError naming the option and what the section defines (or that it defines none).
    also: a further allowed value the caller handles itself, e.g. "none"."""
    if not name:
        return {}
    if name not in sets:
        defined = ", ".join(sets) or "it defines none"
        raise ConfigError(option, name, f"{also + ' or ' if also else ''}a name under {section} in the config ({defined})")
    return sets[name]


def number_list(option: str, text: str, what: str) -> tuple:
    """A comma list of numbers from a command-line option ("-30,0,30"); anything else is a
    ConfigError naming the option and the unit expected."""
    try:
        values = tuple(float(x) for x in text.split(",") if x.strip())
    except ValueError:
        values = ()
    if not values:
        raise ConfigError(option, text, f"a comma list of {what}")
    return values


def name_list(option: str, text: str, allowed) -> tuple:
    """A comma list of names from a command-line option, each one of `allowed`; the first that
    is not is a ConfigError naming the option and the names allowed."""
    names = tuple(x.strip() for x in text.split(",") if x.strip())
    bad = [x for x in names if x not in allowed] or ([] if names else [text])
    if bad:
        raise ConfigError(option, bad[0], "a comma list of " + ", ".join(allowed))
    return names


# logging.max_file_mb: cut a run's log into parts of about this size, 0: one file;
# logging.keep_total_mb: the directory's run logs kept under this total, oldest deleted first,
# 0: keep everything (drivers/mcap_log.py)
LOG_BUDGET_SCHEMA = {"max_file_mb": Num(0.0, 1e6), "keep_total_mb": Num(0.0, 1e9)}


def check_log_budget(logging_cfg: dict) -> None:
    """A budget must hold what it never deletes: a live run's first part and the part it writes."""
    from drivers.errors import ConfigError
    part, total = logging_cfg["max_file_mb"], logging_cfg["keep_total_mb"]
    if total and part and total < 2 * part:
        raise ConfigError("logging.keep_total_mb", total,
                          f"0 (keep all) or at least 2 x logging.max_file_mb ({2 * part:g}): a live run's first "
                          "and current parts are never deleted")


def validate(data: Any, schema: Any, path: str = "") -> Any:
    """Return a validated deep copy of `data`; raise ConfigError on the first problem."""
    if isinstance(schema, dict):
        if not isinstance(data, dict):
            raise ConfigError(path or "<root>", data, "a mapping with keys " + ", ".join(schema))
        unknown = sorted(set(data) - set(schema))
        if unknown:
            value = data[unknown[0]]
            if isinstance(value, (dict, list)):     # a whole section would bury the message
                value = f"<a mapping of {len(value)} keys>" if isinstance(value, dict) else f"<a list of {len(value)} items>"
            raise ConfigError(f"{path}.{unknown[0]}".lstrip("."), value,
                              "no such key; allowed here: " + ", ".join(schema))
        out = {}
        for key, sub in schema.items():
            full = f"{path}.{key}".lstrip(".")
            if key not in data:
                if getattr(sub, "absent_is_empty", False):
                    out[key] = {}
                    continue
                raise ConfigError(full, "<missing>", "a value is required")
            out[key] = validate(data[key], sub, full)
        return out
    return schema.check(path, data)


def _merge(base: dict, over: dict) -> dict:
    out = copy.deepcopy(base)
    for k, v in over.items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def read_yaml(path: str | Path, _depth: int = 0) -> dict:
    """Read a YAML file; a top-level `base: other.yaml` (relative to it) is loaded first and
    this file's keys are merged over it, so a rig file only says what differs."""
    p = Path(path)
    try:
        raw = parse_yaml(p.read_text())
    except FileNotFoundError:
        raise ConfigError(str(p), "<file>", "an existing YAML file") from None
    except DuplicateKey as exc:
        raise ConfigError(f"{p}: {exc.path}", f"<line {exc.line}>",
                          f"a key given once (it is already at line {exc.first_line})") from None
    except yaml.YAMLError as exc:
        raise ConfigError(str(p), "<file>", f"valid YAML ({exc})") from None
    if isinstance(raw, dict) and "base" in raw:
        if _depth > 4:
            raise ConfigError(f"{p}: base", raw["base"], "at most 4 levels of base files")
        parent = read_yaml(p.parent / str(raw.pop("base")), _depth + 1)
        raw = _merge(parent, raw)
    return raw


def load_yaml(path: str | Path, schema: dict) -> dict:
    return validate(read_yaml(path), schema)


def set_path(cfg: dict, dotted: str, value: Any) -> dict:
    """Copy of cfg with one dotted key replaced (for overrides like control.boom.kw=0.2)."""
    out = copy.deepcopy(cfg)
    node = out
    keys = dotted.split(".")
    for k in keys[:-1]:
        if not isinstance(node, dict) or k not in node:
            raise ConfigError(dotted, value, "an existing key")
        node = node[k]
    if keys[-1] not in node:
        raise ConfigError(dotted, value, "an existing key")
    node[keys[-1]] = value
    return out


def parse_overrides(items) -> dict:
    """['a.b=1', 'bus.channel=vcan0'] -> {'a.b': 1, 'bus.channel': 'vcan0'} (values parsed as YAML)."""
    out = {}
    for item in items or []:
        key, eq, value = item.partition("=")
        if not eq or not key.strip():
            raise ConfigError("--set", item, "KEY=VALUE, e.g. bus.channel=vcan0")
        try:
            out[key] = parse_yaml(value)
        except yaml.YAMLError as exc:
            why = " ".join(str(exc).split())
            raise ConfigError(f"--set {key}", value, f"a YAML value ({why})") from None
    return out


def override_arg(item: str) -> str:
    """An argparse type for `--set KEY=VALUE`: a malformed one is a usage error (exit 2) that
    names it and what is allowed, before anything starts (it was a Python traceback)."""
    import argparse
    try:
        parse_overrides([item])
    except ConfigError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return item


def cli_number(what: str, lo: float, lo_open: bool = True):
    """An argparse type: a finite number above lo (or at least lo), else a usage error that says
    what was given and what is allowed (argparse's own 'invalid float value' says neither)."""
    import argparse

    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            v = math.nan
        if not math.isfinite(v) or v < lo or (lo_open and v == lo):
            raise argparse.ArgumentTypeError(f"{text!r}: expected {what} {'>' if lo_open else '>='} {lo:g}")
        return v
    return parse

