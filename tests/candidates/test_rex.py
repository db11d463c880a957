"""The randomised exchange (REX) over many candidates, against cvxpy + Clarabel and brute force."""

from __future__ import annotations

import numpy as np
import pytest

from optdesign import criteria as C
from optdesign.candidates import relax as rx
from optdesign.candidates import rex, scaling
from optdesign.models import PlanarModel


@pytest.fixture(scope="module")
def planar_blocks() -> np.ndarray:
    # Tight joint limits: with +-170 deg the optimum reaches Hadamard's bound on a large face
    # (every candidate's sensitivity equals p) and nothing can be screened.
    lim = np.radians(40.0)
    m = PlanarModel(np.linspace(1.0, 0.3, 6), np.full(6, -lim), np.full(6, lim), 1e-4)
    return m.weighted_jacobian(m.random_poses(250, np.random.default_rng(7)))


def _objective(crit, M: np.ndarray) -> float:
    return C.log_det(M) if crit.name == "D" else -float(np.trace(np.linalg.inv(M)))


@pytest.mark.parametrize("crit", [C.D, C.A])
def test_pair_step_is_the_best_step_on_a_grid(planar_blocks, crit) -> None:
    # The optimal move of weight between two candidates, against a brute-force scan of the
    # criterion itself along the line (no eigenvalues, no Woodbury).
    Bn, _ = scaling.normalise(planar_blocks[:200])
    r = Bn.shape[1]
    w = np.random.default_rng(1).dirichlet(np.ones(200))
    M = np.einsum("k,kri,krj->ij", w, Bn, Bn)
    Ni = np.linalg.inv(M)
    sign = np.concatenate([np.ones(r), -np.ones(r)])
    for k, l in ((3, 17), (50, 120), (199, 0)):
        U = np.concatenate([Bn[l], Bn[k]])
        Y = U @ Ni
        lam, V = np.linalg.eig(sign[:, None] * (Y @ U.T))
        lam, V = lam.real, V.real
        q = None
        if crit.name == "A":
            q = np.einsum("ij,ji->i", np.linalg.solve(V, sign[:, None] * (Y @ Y.T)), V)
        a = rex.pair_step(lam, q, -w[l], w[k])
        Ak, Al = Bn[k].T @ Bn[k], Bn[l].T @ Bn[l]
        grid = np.linspace(-w[l], w[k], 4001)
        vals = [_objective(crit, M + t * (Al - Ak)) for t in grid]
        best = _objective(crit, M + a * (Al - Ak))
        assert -w[l] <= a <= w[k]
        assert best >= max(vals) - 1e-12 * abs(max(vals))


@pytest.mark.parametrize("crit", [C.D, C.A])
def test_rex_reaches_clarabels_optimum_within_its_gap(planar_blocks, crit) -> None:
    Bn, sc = scaling.normalise(planar_blocks)
    p = Bn.shape[2]
    T = np.arange(50)
    lr = rex.rex(planar_blocks, sc.c, crit, np.ones(p), 1e-7, 200, T, np.full(50, 0.02))
    cv = rx.relax_cvxpy(Bn, crit)
    out = lr.relax
    assert out.converged and out.gap <= 1e-7 and lr.rounds > 1
    assert out.weights.min() >= 0 and out.weights.sum() == pytest.approx(1.0, abs=1e-12)
    # REX's value is the criterion of its weights; its certificate bounds the optimum.
    M = np.einsum("k,kri,krj->ij", out.weights, Bn, Bn)
    assert out.value == pytest.approx(crit.value(M, np.ones(p)), rel=1e-9)
    if crit.name == "D":
        assert out.value <= cv.value + 1e-6
        assert out.value >= cv.value - p * np.log1p(out.gap) - 1e-6
    else:
        assert out.value >= cv.value * (1 - 1e-6)
        assert out.value <= cv.value * (1 + out.gap) + 1e-9
    if crit.name == "D":
        assert lr.dropped > 0                       # the screening ran and removed candidates
