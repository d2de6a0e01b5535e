"""SocketCAN vcan0 tests: run where vcan0 exists (a rig whose kernel has vcan: `make vcan`), or
inside the virtme-ng guest that `make test` boots on a host without CAN (rig/vcan_guest.py).

The guest runner sets HIL_VCAN_CONFIG (the slow-motion rig config: Python in an emulated guest
is ~16x slower) and HIL_VCAN_OUT (a directory shared with the host, under logs/vcan/), so the
candump logs and MCAP files outlive the guest.
"""
import os
import shutil
import socket
from pathlib import Path

import pytest

from tests.conftest import ROOT

IFACE = "vcan0"


def _why_not() -> str:
    if not hasattr(socket, "AF_CAN"):
        return "this Python has no AF_CAN"
    try:
        s = socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW)
    except OSError as exc:
        return f"this kernel has no CAN ({exc.strerror}); `make test` runs these in a virtme-ng guest"
    try:
        s.bind((IFACE,))
    except OSError as exc:
        return f"no {IFACE} ({exc.strerror}): create it with `make vcan` (root)"
    finally:
        s.close()
    for tool in ("candump", "cansend"):
        if shutil.which(tool) is None:
            return f"{tool} missing: install Debian's can-utils"
    return ""


def pytest_collection_modifyitems(config, items):
    why = _why_not()
    if why:
        for item in items:
            if "tests/vcan/" in str(item.fspath).replace(os.sep, "/"):
                item.add_marker(pytest.mark.skip(reason=f"vcan: {why}"))


@pytest.fixture(scope="session")
def vcan_config() -> Path:
    return Path(os.environ.get("HIL_VCAN_CONFIG", ROOT / "config" / "rig-vcan.yaml"))


@pytest.fixture(scope="session")
def vcan_out(tmp_path_factory) -> Path:
    out = os.environ.get("HIL_VCAN_OUT")
    if out:
        Path(out).mkdir(parents=True, exist_ok=True)
        return Path(out)
    return tmp_path_factory.mktemp("vcan")
