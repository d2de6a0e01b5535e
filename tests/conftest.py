import copy
from pathlib import Path

import pytest

from drivers import excavator_config

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "config" / "excavator.yaml"
DBC = ROOT / "config" / "excavator.dbc"


def lockstep_line(cfg, phase_s=0.005):
    """Closed-loop straight line in lockstep: the rig's cell runner (errors on ground truth over
    the RUN window)."""
    from rig.cells import run_cell
    return run_cell(cfg, phase_s=phase_s)


@pytest.fixture(scope="session")
def base_cfg():
    return excavator_config.load(CONFIG)


@pytest.fixture
def cfg(base_cfg):
    return copy.deepcopy(base_cfg)
