"""firmware_py and sim_hil import drivers, never each other.  The rig (lockstep experiments,
tuning) composes both and is reached only from the firmware's command-line front door."""
import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def imported_packages(pkg: str) -> set:
    found = set()
    for path in (ROOT / pkg).rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                found |= {(a.name.split(".")[0], str(path)) for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                found.add((node.module.split(".")[0], str(path)))
    return found


def test_firmware_never_imports_the_simulator():
    bad = [p for mod, p in imported_packages("firmware_py") if mod == "sim_hil"]
    assert bad == []


def test_only_the_firmware_command_line_reaches_the_rig():
    bad = [p for mod, p in imported_packages("firmware_py") if mod == "rig" and not p.endswith("firmware_py/__main__.py")]
    assert bad == []
    assert [p for mod, p in imported_packages("sim_hil") if mod == "rig"] == []


def test_simulator_never_imports_the_firmware():
    bad = [p for mod, p in imported_packages("sim_hil") if mod == "firmware_py"]
    assert bad == []


def test_drivers_import_neither():
    bad = [p for mod, p in imported_packages("drivers") if mod in ("sim_hil", "firmware_py", "rig")]
    assert bad == []


# Every read of the wall clock in the product, and why it may read it (reliability.md row 22: a
# wall-clock jump changes nothing; deadlines, timers, log stamps and freshness run on
# CLOCK_MONOTONIC).  None of these decides when anything happens.
WALL_CLOCK_ALLOWED = {
    ("drivers/mavlink_signing.py", "time.time"): "MAVLink 2 signing's timestamp is defined in wall-clock units, "
                                                 "read once when a link starts",
    ("drivers/can/bus.py", "time.time"): "python-can's udp_multicast wire format carries a wall stamp; "
                                         "receivers stamp frames on their own monotonic clock",
    ("drivers/can/recording.py", "time.time"): "exported candump/BLF files carry absolute stamps",
    ("drivers/run_marker.py", "time.gmtime"): "the run marker's text says since when, for a person",
    ("drivers/mcap_log.py", "time.gmtime"): "the log file's name",
}
WALL_CLOCK_CALLS = {"time.time", "time.time_ns", "time.gmtime", "time.localtime", "time.ctime", "time.asctime",
                    "datetime.now", "datetime.utcnow", "datetime.today", "date.today"}


def wall_clock_reads() -> set:
    found = set()
    for pkg in ("firmware_py", "sim_hil", "drivers"):
        for path in sorted((ROOT / pkg).rglob("*.py")):
            rel = str(path.relative_to(ROOT))
            for node in ast.walk(ast.parse(path.read_text())):
                if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name):
                    name = f"{node.value.id}.{node.attr}"
                    if name in WALL_CLOCK_CALLS or node.attr in ("CLOCK_REALTIME", "CLOCK_REALTIME_COARSE"):
                        found.add((rel, name))
                elif isinstance(node, ast.Name) and node.id in ("CLOCK_REALTIME", "CLOCK_REALTIME_COARSE"):
                    found.add((rel, node.id))
                elif isinstance(node, ast.ImportFrom) and node.module in ("time", "datetime"):
                    for a in node.names:
                        if f"{node.module}.{a.name}" in WALL_CLOCK_CALLS or a.name in ("time", "datetime", "date"):
                            found.add((rel, f"from {node.module} import {a.name}"))
    return found


def test_nothing_but_the_listed_reads_touches_the_wall_clock():
    assert wall_clock_reads() == set(WALL_CLOCK_ALLOWED)
