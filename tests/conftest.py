"""Shared fixtures: the seed paper's robots and plan, built independently of the shipped files."""

from __future__ import annotations

import os

# Two xdist workers on two cores: threaded BLAS in each only adds contention (an SVD of
# 2400 x 48 went from 2 ms to 0.4 s). Must be set before numpy is imported.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

# Tests compute every figure anew: the on-disk cache of bounds (optdesign.formats.cache) is
# off unless a test turns it on in a folder of its own; subprocesses inherit this.
os.environ["OPTDESIGN_CACHE_DIR"] = "off"

import numpy as np  # noqa: E402
import pytest

from optdesign import PlanarModel, load_example, load_plan

PI = np.pi


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption("--run-slow", action="store_true", default=False,
                     help="also run the tests marked slow (the whole generated problem matrix)")


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    if config.getoption("--run-slow"):
        return
    skip = pytest.mark.skip(reason="slow: give --run-slow")
    for item in items:
        if "slow" in item.keywords:
            item.add_marker(skip)


def paper_plan_eq10() -> np.ndarray:
    """The seed paper's plan (10) with the free angles (11), the shift 'pi_2' read as pi."""
    a = [0.0, -PI / 3, -2 * PI / 3]
    beta, gamma, d1, d2, chi, phi = 0.0, 0.0, -2 * PI / 3, -PI / 2, PI / 6, PI / 2
    rows = []
    for k, sh in enumerate([0.0, 2 * PI / 3, -2 * PI / 3]):
        for c2, c5, c6 in [(d1, chi, phi), (d1 + PI, chi, phi + PI),
                           (d2, chi + PI, phi + d1 - d2), (d2 + PI, chi + PI, phi + d1 - d2 + PI)]:
            rows.append([a[k], c2, gamma + sh, beta + sh, c5, c6])
    return np.array(rows)


@pytest.fixture
def paper6():
    return load_example("paper-6dof")


@pytest.fixture
def paper6_plan():
    return load_plan("paper-6dof-eq10")


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


def random_planar(rng: np.random.Generator, n: int, sigma: float = 1e-4) -> PlanarModel:
    lengths = rng.uniform(0.2, 1.5, n)
    return PlanarModel(lengths, np.full(n, -PI), np.full(n, PI), sigma, name=f"rand{n}")


# Property tests explore the same examples on every run (in CI as here): a failure found once
# is found again, and a green suite stays green. Run with HYPOTHESIS_PROFILE=explore to search anew.
from hypothesis import settings as _hyp_settings  # noqa: E402

_hyp_settings.register_profile("repeatable", derandomize=True)
_hyp_settings.register_profile("explore", derandomize=False)
_hyp_settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "repeatable"))
