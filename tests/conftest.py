import numpy as np
import pytest

from drake_ofnmpc import ManipulatorParams


@pytest.fixture
def params():
    return ManipulatorParams()


@pytest.fixture
def rng():
    return np.random.default_rng(1234)


# Hypothesis: the default profile is derandomized (the same examples on every
# machine, so CI cannot turn red by chance); HYPOTHESIS_PROFILE=thorough runs
# many random examples (e.g. before a release).
import os  # noqa: E402

from hypothesis import settings  # noqa: E402

settings.register_profile("default", derandomize=True, print_blob=True)
settings.register_profile("thorough", derandomize=False, max_examples=1000)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "default"))
