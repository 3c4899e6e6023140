import numpy as np
import pytest

from drake_ofnmpc import ManipulatorParams


@pytest.fixture
def params():
    return ManipulatorParams()


@pytest.fixture
def rng():
    return np.random.default_rng(1234)
