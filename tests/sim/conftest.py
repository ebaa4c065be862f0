import os

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")

from rotipbot.sim.cell import CellConfig
from rotipbot.sim.scenarios import PressRoll, SimRig, press


@pytest.fixture
def make_rig():
    rigs = []

    def make(**kw):
        rig = SimRig.create(CellConfig(**kw))
        rigs.append(rig)
        return rig

    yield make
    for r in rigs:
        r.close()


@pytest.fixture(scope="module")
def pressed_rig():
    rig = SimRig.create(CellConfig(n_sheets=3, material="coated"))
    press(rig, PressRoll())
    yield rig
    rig.close()
