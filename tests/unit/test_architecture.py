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
