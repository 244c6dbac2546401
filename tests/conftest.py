import os

import numpy as np
import pytest
from hypothesis import HealthCheck, settings

# The fuzz tests (marked `fuzz`) stay fast in the suite and run long under `make fuzz`. No deadline:
# a first call may compile or load a kernel, and 2 shared cores make timings noisy.
settings.register_profile("suite", max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
settings.register_profile("fuzz", max_examples=3000, deadline=None, suppress_health_check=[HealthCheck.too_slow])
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "suite"))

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


@pytest.fixture(scope="session")
def sled(tmp_path_factory):
    """A synthetic 1 kg sled with two contact spheres, generated and compiled on demand."""
    pytest.importorskip("sympy", reason="building the test sled needs the [generate] extra")
    from pathlib import Path

    from gaitsim._kernels import Kernel
    from gaitsim.core.model import Model
    from modelgen.build import compile_model, import_extension
    from modelgen.derive import derive
    from modelgen.emit import emit
    from modelgen.spec import load_spec

    tmp = tmp_path_factory.mktemp("sled")
    emit(derive(load_spec(Path(__file__).parent / "specs" / "sled.toml")), tmp, spec_rel="tests/specs/sled.toml")
    path, _ = compile_model(tmp / "sled", tmp / "build")
    return Model(Kernel(import_extension(path).model))
