import os

import numpy as np
import pytest

from rotipbot.sensor import load_calibration

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")  # torch/onnxruntime threads must not spin between tests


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
