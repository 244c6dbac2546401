import numpy as np
import pytest

from gaitsim import load_model


@pytest.fixture(scope="session")
def model():
    return load_model("gait2d")


@pytest.fixture(scope="session")
def params(model):
    return model.default_parameters()


def random_states(model, n, seed):
    """Random states spanning gait-like and far-from-gait configurations and rates."""
    rng = np.random.default_rng(seed)
    q_scale = np.array([1.0, 1.0, 1.0, 1.5, 1.5, 1.0, 1.5, 1.5, 1.0])
    q = rng.uniform(-1, 1, (n, model.nq)) * q_scale
    u = rng.normal(0.0, 2.0, (n, model.nq))
    return np.hstack([q, u])
