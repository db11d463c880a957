"""Exact Jacobian derivatives at any number of poses (the relaxation's box searches) against
central differences of the numpy Jacobian, and the relaxation bound they give against the
one central differences give."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("casadi")

import optdesign  # noqa: E402
from optdesign import criteria as C  # noqa: E402
from optdesign.candidates import CandidateSettings  # noqa: E402
from optdesign.candidates.box import fd_blocks  # noqa: E402
from optdesign.solvers import candidate  # noqa: E402
from optdesign.kernels.pose import PoseDerivatives, pose_derivatives  # noqa: E402


@pytest.mark.parametrize("name", ["ur5", "paper-6dof"])
@pytest.mark.parametrize("N", [1, PoseDerivatives.CHUNK, PoseDerivatives.CHUNK + 1, 2 * PoseDerivatives.CHUNK + 3])
def test_exact_derivatives_equal_central_differences(name, N) -> None:  # noqa: ANN001
    model = optdesign.load_example(name)
    pd = pose_derivatives(model)
    assert pd is not None and pose_derivatives(model) is pd       # one per model
    from optdesign.solvers.nlp.engine import clear_engines

    clear_engines()                                  # kept with the engines, forgotten with them
    assert pose_derivatives(model) is not pd
    pd = pose_derivatives(model)
    q = model.random_poses(N, np.random.default_rng(N))
    J, D = pd(q)
    inf = np.full(model.n_joints, np.inf)
    B, dB = fd_blocks(model.weighted_jacobian, q, -inf, inf)
    assert J.shape == B.shape and D.shape == dB.shape
    np.testing.assert_allclose(J, B, rtol=0, atol=1e-13 * np.abs(B).max())
    # central differences with h = 1e-6: truncation ~h^2, rounding ~eps/h, relative to the scale
    np.testing.assert_allclose(D, dB, rtol=0, atol=1e-8 * np.abs(dB).max())
    # and pose by pose: the chunking (padding of the last chunk) does not mix poses
    J1, D1 = pd(q[-1:])
    np.testing.assert_array_equal(J1[0], J[-1])
    np.testing.assert_array_equal(D1[0], D[-1])


def test_the_bound_with_exact_derivatives_matches_central_differences(monkeypatch) -> None:
    """The same relaxation over the box with the exact derivatives and with central
    differences: both certified bounds hold for the other's design, and they agree to the
    looser one's KW gap."""
    model = optdesign.load_example("ur5")
    st = CandidateSettings.from_options({"polish": False, "box_rounds": 1, "n_candidates": 300,
                                         "starts": 1}, "test")
    exact, _ = candidate.box_design(model, 12, C.D, st, np.random.default_rng(0), "relax")
    monkeypatch.setattr(candidate, "_jacobian_of", lambda m: m.weighted_jacobian)
    fd, _ = candidate.box_design(model, 12, C.D, st, np.random.default_rng(0), "relax")
    p = model.n_params
    gap = max(exact.info["kw_gap"], fd.info["kw_gap"])
    assert abs(exact.bounds.log_det_max - fd.bounds.log_det_max) <= p * 2 * gap
    assert exact.value <= fd.bounds.log_det_max + 1e-9 and fd.value <= exact.bounds.log_det_max + 1e-9
