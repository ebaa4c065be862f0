import os

import numpy as np
import pytest
from hypothesis import settings

from rotipbot.sensor import load_calibration

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")  # torch/onnxruntime threads must not spin between tests

# the same examples on every run, so that a CI verdict comes out again; HYPOTHESIS_PROFILE=explore
# draws new ones (a failure found there becomes an explicit example)
settings.register_profile("repeatable", derandomize=True)
settings.register_profile("explore", derandomize=False)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "repeatable"))


@pytest.fixture(scope="session")
def model():
    return load_calibration()


@pytest.fixture(scope="session")
def offset_model(model):
    """A sensor whose camera is off the tip axis, so no test passes by symmetry."""
    return model.with_offset([0.0007, -0.0005, 0.021])


@pytest.fixture
def rng():
    return np.random.default_rng(1234)


@pytest.fixture
def make_episode_setup():
    """A simulated rig, the strategy on it and its marker viewpoints, closed afterwards."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    from rotipbot.sim.episode import EpisodeConfig, build_episode

    made = []

    def make(**kw):
        setup = build_episode(EpisodeConfig(**kw))
        made.append(setup)
        return setup

    yield make
    for rig, *_ in made:
        rig.close()
