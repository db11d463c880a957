"""Parallel-axis sub-chains of spatial arms and their pattern seeds (benchmarks/experiments/parallel_subchains.py).

Independent truths:
* joint axes from finite differences of the flange rotation (R(q + h e_j) R(q)^T = exp(h [w_j])),
  and from the DH / modified-DH alpha table of the robot file (consecutive axes are parallel
  exactly when the twist angle between them is 0 or 180 deg);
* planar link lengths: the DH a-values, and the last one |d x / d q_j| (the marker's distance
  from the last axis) by finite differences of model.measure;
* the planar information sub-block built from finite differences of model.measure in q only:
  for a link i of the run (axis a), rotating that link alone moves the marker by
  r_i = dx/dq_i - dx/dq_{i+1} (= a x L_i), lengthening it by u_i = -(a x r_i)/|r_i|; with
  these columns per pose, Hadamard's inequality gives det M <= prod diag(M) = prod m |col|^2,
  with equality exactly when M is diagonal (the seed paper's eq. 4).
"""

from __future__ import annotations

import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

from optdesign import load_example
from optdesign.io import example_path

# The experiment module is not installed: it lives beside the experiment scripts.
sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks" / "experiments"))
from parallel_subchains import parallel_runs, parallel_subchain_seeds, planar_subchain  # noqa: E402

H = 1e-6


def fd_axes(model, q: np.ndarray) -> np.ndarray:
    """World joint axes (n, 3) at pose q from central differences of the flange rotation."""
    full = getattr(model, "full", model)
    n = q.size
    out = []
    for j in range(n):
        e = np.zeros(n)
        e[j] = H
        Rp, Rm = full.flange(q + e)[0, :3, :3], full.flange(q - e)[0, :3, :3]
        W = (Rp - Rm) @ full.flange(q)[0, :3, :3].T / (2 * H)  # the skew matrix [w_j]
        w = np.array([W[2, 1] - W[1, 2], W[0, 2] - W[2, 0], W[1, 0] - W[0, 1]]) / 2
        out.append(w / np.linalg.norm(w))
    return np.array(out)


def fd_dq(model, q: np.ndarray) -> np.ndarray:
    """d(marker)/dq (n, 3) at pose q by central differences of model.measure."""
    n = q.size
    cols = []
    for j in range(n):
        e = np.zeros(n)
        e[j] = H
        cols.append((model.measure((q + e)[None])[0, :3] - model.measure((q - e)[None])[0, :3]) / (2 * H))
    return np.array(cols)


def runs_from_axes(axes: np.ndarray, tol: float = 1e-6) -> list[tuple[int, ...]]:
    runs, j, n = [], 0, len(axes)
    while j < n:
        k = j
        while k + 1 < n and np.linalg.norm(np.cross(axes[j], axes[k + 1])) < tol:
            k += 1
        if k > j:
            runs.append(tuple(range(j, k + 1)))
        j = k + 1
    return runs


def runs_from_table(name: str) -> list[tuple[int, ...]]:
    cfg = tomllib.loads(example_path(name).read_text())["robot"]
    alpha = np.radians(cfg["alpha_deg"])
    n = len(alpha)
    # parallel[i]: joints i and i+1 (0-based) parallel. DH: alpha_i (row i); MDH: alpha_{i} sits in row i+1.
    tw = alpha[:n - 1] if cfg["kind"] == "dh" else alpha[1:]
    parallel = list(np.abs(np.sin(tw)) < 1e-9)
    runs, j = [], 0
    while j < n - 1:
        if parallel[j]:
            k = j
            while k < n - 1 and parallel[k]:
                k += 1
            runs.append(tuple(range(j, k + 1)))
            j = k
        j += 1
    return runs


EXPECTED = {"ur5": [(1, 2, 3)], "ur5-mdh": [(1, 2, 3)], "ur5-urdf": [(1, 2, 3)], "puma560": [(1, 2)]}


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_runs_match_finite_difference_axes(name: str) -> None:
    model = load_example(name)
    got = [r.joints for r in parallel_runs(model)]
    n = model.n_joints
    q = np.clip(np.zeros(n), model.lower, model.upper)
    assert got == runs_from_axes(fd_axes(model, q)) == EXPECTED[name]
    # the axes stay parallel (and the others not) away from home: the run is a property of the arm
    q2 = np.random.default_rng(3).uniform(model.lower, model.upper)
    assert runs_from_axes(fd_axes(model, q2)) == EXPECTED[name]
    if name != "ur5-urdf":
        assert runs_from_table(name) == EXPECTED[name]


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_planar_link_lengths(name: str) -> None:
    model = load_example(name)
    (run,) = parallel_runs(model)
    a_m = {"ur5": [0.425, 0.39225], "ur5-mdh": [0.425, 0.39225], "ur5-urdf": [0.425, 0.39225],
           "puma560": [0.4318]}[name]  # |a| of the DH table between the parallel axes
    np.testing.assert_allclose(run.link_lengths[:-1], a_m, rtol=0, atol=1e-9)
    q = np.clip(np.zeros(model.n_joints), model.lower, model.upper)
    g = fd_dq(model, q)
    np.testing.assert_allclose(run.link_lengths[-1], np.linalg.norm(g[run.joints[-1]]), rtol=1e-6)


@pytest.mark.parametrize("name", sorted(EXPECTED))
@pytest.mark.parametrize("m", [5, 12])
def test_seeds_shape_and_limits(name: str, m: int) -> None:
    model = load_example(name)
    seeds = parallel_subchain_seeds(model, m, np.random.default_rng(0), n_seeds=3)
    assert len(seeds) == 3
    for q in seeds:
        assert q.shape == (m, model.n_joints)
        assert np.all(q >= model.lower) and np.all(q <= model.upper)
    assert not np.allclose(seeds[0], seeds[1])


def planar_block(model, q: np.ndarray, joints: tuple[int, ...]) -> tuple[np.ndarray, np.ndarray]:
    """The in-plane information sub-block M (2k x 2k) and its Hadamard bound prod diag, per the module doc."""
    k = len(joints)
    M = np.zeros((2 * k, 2 * k))
    for qk in q:
        g = fd_dq(model, qk)[list(joints)]
        a = fd_axes(model, qk)[joints[0]]
        r = [g[i] - g[i + 1] for i in range(k - 1)] + [g[k - 1]]
        u = [-np.cross(a, ri) / np.linalg.norm(ri) for ri in r]
        C = np.column_stack(u + r)
        M += C.T @ C
    return M, np.diag(M)


def test_ur5_pattern_seed_makes_the_planar_block_diagonal() -> None:
    model = load_example("ur5")
    (run,) = parallel_runs(model)
    m = 12
    seeds = parallel_subchain_seeds(model, m, np.random.default_rng(1), n_seeds=3, others="fixed")
    # later seeds shift the pattern columns by constants (eq. 4 is invariant): they differ in the run
    assert not np.allclose(seeds[0][:, run.joints[1]], seeds[1][:, run.joints[1]])
    for q in seeds:
        axes = fd_axes(model, q[0])
        assert all(axes[j] @ axes[run.joints[0]] > 0 for j in run.joints)  # signs +1: the columns apply
        M, d = planar_block(model, q, run.joints)
        corr = M / np.sqrt(np.outer(d, d))
        assert np.max(np.abs(corr - np.eye(len(d)))) < 1e-6
        # diagonal m * (1, 1, 1, l1^2, l2^2, l3^2): unit link directions, lever arms |a2|, |a3|, marker
        l3 = np.linalg.norm(fd_dq(model, q[0])[run.joints[-1]])
        np.testing.assert_allclose(d, m * np.array([1, 1, 1, 0.425 ** 2, 0.39225 ** 2, l3 ** 2]), rtol=1e-6)
        # D-optimal for the block: log det reaches Hadamard's bound
        assert np.linalg.slogdet(M)[1] == pytest.approx(np.sum(np.log(d)), abs=1e-6)
    # the same block is far from diagonal for random poses (the check can fail)
    Mr, dr = planar_block(model, model.random_poses(m, np.random.default_rng(2)), run.joints)
    assert np.linalg.slogdet(Mr)[1] < np.sum(np.log(dr)) - 0.1


def test_planar_subchain_limits_follow_phases() -> None:
    model = load_example("puma560")
    (run,) = parallel_runs(model)
    pm = planar_subchain(model, run)
    # planar angle Q = s q + c: the range width is the joint's own
    np.testing.assert_allclose(pm.upper - pm.lower, (model.upper - model.lower)[list(run.joints)])
    np.testing.assert_allclose(pm.link_lengths, run.link_lengths)


def test_no_runs_within_a_negative_tolerance() -> None:
    model = load_example("puma560")
    runs = parallel_runs(model, tol=-1.0)  # nothing is parallel within a negative tolerance
    assert runs == [] and parallel_subchain_seeds(model, 6, 0, runs=runs) == []
