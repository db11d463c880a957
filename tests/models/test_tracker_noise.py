"""The laser tracker's noise model (range-dependent, anisotropic) against independent truths.

Truths: an information matrix sum J^T R^-1 J written here (R built from the tracker position
with an explicit orthonormal basis U, J by central differences of the robot's positions);
the exact NLP derivatives against central differences of the numpy criterion; certified
bounds (efficiency <= 1); a Monte-Carlo calibration drawing the anisotropic noise, whose
whitened errors must have unit variance.
"""

from __future__ import annotations

import copy
import tomllib
from pathlib import Path

import numpy as np
import pytest

import optdesign
from optdesign import criteria as C
from optdesign.errors import RobotFileError
from optdesign.io.examples import example_path
from optdesign.io.robot_files import robot_from_dict
from optdesign.models.noise import RANGE_EPS_M, TrackerNoise
from optdesign.simulate import simulate

DIST = [1e-5, 3e-7]        # a current tracker: 10 um + 0.3 um/m along the line of sight
TRANS = [1.5e-5, 6e-6]     # and 15 um + 6 um/m across it
TRACKER = [2.5, 0.3, 0.4]


def _cfg(name: str = "ur5", **meas) -> dict:
    p = Path(example_path(name))
    cfg = tomllib.loads(p.read_text())
    m = cfg.setdefault("measurement", {})
    m.pop("noise_std_m", None)
    if meas.get("kind") == "pose":
        m.pop("markers_m", None)
    m.update(noise_model="tracker", distance_std_m=DIST, transverse_std_m=TRANS)
    m.update(meas)
    return cfg


def _model(name: str = "ur5", **meas):
    meas.setdefault("tracker_position_m", TRACKER)
    return robot_from_dict(_cfg(name, **meas), Path(example_path(name)).parent, f"robot file '{name}'")


@pytest.fixture(scope="module")
def ur5t():
    return _model(markers_m=[[0.05, 0.0, 0.03]])


def _independent_information(model, q, tracker, noise_rad=None, h=1e-6):
    """sum_k J_k^T R_k^-1 J_k from the positions alone: R = U diag(sr^2, st^2, st^2) U^T."""
    p, r = model.n_params, model.n_meas
    M = np.zeros((p, p))
    y0 = model.measure(q)
    J = np.empty((q.shape[0], r, p))
    for i in range(p):
        e = np.zeros(p)
        e[i] = h
        J[:, :, i] = (model.measure(q, e) - model.measure(q, -e)) / (2 * h)
    npos = 3 if noise_rad is not None else r
    for k in range(q.shape[0]):
        R = np.zeros((r, r))
        for j in range(npos // 3):
            d = y0[k, 3 * j:3 * j + 3] - np.asarray(tracker)
            rho = np.linalg.norm(d)
            u = d / rho
            # two unit vectors across the line of sight, by Gram-Schmidt on a fixed axis
            a = np.array([0.0, 0.0, 1.0]) if abs(u[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
            v = a - (a @ u) * u
            v /= np.linalg.norm(v)
            U = np.column_stack([u, v, np.cross(u, v)])
            s = np.array([DIST[0] + DIST[1] * rho, TRANS[0] + TRANS[1] * rho, TRANS[0] + TRANS[1] * rho])
            R[3 * j:3 * j + 3, 3 * j:3 * j + 3] = U @ np.diag(s ** 2) @ U.T
        for i in range(npos, r):
            R[i, i] = noise_rad ** 2
        M += J[k].T @ np.linalg.solve(R, J[k])
    return M


# -- 1. evaluate equals an independent sum J^T R^-1 J ---------------------------------------------
def test_evaluate_equals_independent_information(ur5t) -> None:
    q = ur5t.random_poses(30, np.random.default_rng(1))
    ev = optdesign.evaluate(ur5t, q, bounds=None)
    M = _independent_information(ur5t, q, TRACKER)
    np.testing.assert_allclose(np.linalg.inv(ev.covariance), M, rtol=1e-5, atol=1e-6 * np.abs(M).max())
    assert ev.log_det == pytest.approx(np.linalg.slogdet(M)[1], abs=1e-5)
    # and it is not the isotropic information at either std (the anisotropy matters)
    iso = optdesign.evaluate(_iso(), q, bounds=None)
    assert abs(iso.log_det - ev.log_det) > 1.0


def _iso():
    cfg = _cfg(markers_m=[[0.05, 0.0, 0.03]])
    for k in ("noise_model", "distance_std_m", "transverse_std_m"):
        cfg["measurement"].pop(k)
    cfg["measurement"]["noise_std_m"] = TRANS[0]
    return robot_from_dict(cfg, Path(example_path("ur5")).parent, "iso")


def test_several_markers_each_own_line_of_sight() -> None:
    model = _model(markers_m=[[0.05, 0.0, 0.03], [-0.04, 0.06, 0.02]])
    q = model.random_poses(12, np.random.default_rng(2))
    M = _independent_information(model, q, TRACKER)
    B = model.weighted_jacobian(q)
    np.testing.assert_allclose(np.einsum("kri,krj->ij", B, B), M, rtol=1e-5, atol=1e-6 * np.abs(M).max())


def test_pose_measurement_whitens_the_position_rows_only() -> None:
    model = _model(kind="pose", tool_xyz_m=[0.0, 0.05, 0.1], noise_std_rad=2e-4)
    q = model.random_poses(10, np.random.default_rng(3))
    M = _independent_information(model, q, TRACKER, noise_rad=2e-4)
    B = model.weighted_jacobian(q)
    np.testing.assert_allclose(np.einsum("kri,krj->ij", B, B), M, rtol=1e-5, atol=1e-6 * np.abs(M).max())


def test_marker_at_the_tracker_is_isotropic_transverse() -> None:
    n = TrackerNoise([[1.0, 2.0, 3.0]], DIST, TRANS)
    W = n.point_whitening(np.array([[[1.0, 2.0, 3.0]]]))[0, 0]
    np.testing.assert_allclose(W, np.eye(3) / (TRANS[0] + TRANS[1] * RANGE_EPS_M), rtol=1e-12)
    # far off, the whitening is the inverse square root of R (checked by squaring)
    x = np.array([[[3.0, -1.0, 0.5]]])
    W = n.point_whitening(x)[0, 0]
    np.testing.assert_allclose(W @ n.point_covariance(x)[0, 0] @ W, np.eye(3), atol=1e-12)


def test_tracker_position_from_constraints_and_cell() -> None:
    cfg = _cfg("ur5-cell", markers_m=[[0.08, 0.0, 0.06]])
    m = robot_from_dict(cfg, Path(example_path("ur5-cell")).parent, "cell")
    np.testing.assert_array_equal(m.noise_model.stations[0], m.cell.tracker.position)


# -- validation: one line each ------------------------------------------------------------------------
@pytest.mark.parametrize("meas, msg", [
    ({"distance_std_m": [-1e-5, 0.0]}, "a > 0 and b >= 0"),
    ({"transverse_std_m": [1e-5, -1e-6]}, "a > 0 and b >= 0"),
    ({"transverse_std_m": [1e-5]}, "2 entries"),
    ({"noise_std_m": 1e-4}, "noise_std_m is the isotropic noise"),
    ({"noise_model": "laser"}, "noise_model must be"),
    ({"tracker_position_m": None}, "needs the tracker position"),
])
def test_bad_tracker_noise_is_one_line(meas, msg) -> None:
    cfg = _cfg(tracker_position_m=TRACKER)
    for k, v in meas.items():
        if v is None:
            cfg["measurement"].pop(k)
        else:
            cfg["measurement"][k] = v
    with pytest.raises(RobotFileError, match=msg) as e:
        robot_from_dict(cfg, ".", "f")
    assert "\n" not in str(e.value)


def test_tracker_keys_without_the_tracker_model_refused() -> None:
    cfg = tomllib.loads(Path(example_path("ur5")).read_text())
    cfg["measurement"]["distance_std_m"] = DIST
    with pytest.raises(RobotFileError, match="is for noise_model"):
        robot_from_dict(cfg, ".", "f")


def test_tracker_position_given_twice_refused() -> None:
    cfg = _cfg("ur5-cell", tracker_position_m=TRACKER)
    with pytest.raises(RobotFileError, match="given twice"):
        robot_from_dict(cfg, Path(example_path("ur5-cell")).parent, "f")


# -- 2. the NLP's exact derivatives include dR/dq ----------------------------------------------------
def test_nlp_derivatives_of_the_whitened_objective(ur5t) -> None:
    pytest.importorskip("casadi")
    from optdesign.solvers.nlp.engine import Engine

    m = 12
    eng = Engine(ur5t, m, C.D)
    x = ur5t.random_poses(m, np.random.default_rng(4)).reshape(-1)
    d = eng.derivatives(x, 2)

    def value(xx):  # the numpy criterion: -log det (sum Jw^T Jw) / p
        B = ur5t.weighted_jacobian(xx.reshape(m, -1))
        return -np.linalg.slogdet(np.einsum("kri,krj->ij", B, B))[1] / ur5t.n_params

    h, eye = 1e-6, np.eye(x.size)
    g_fd = np.array([(value(x + h * e) - value(x - h * e)) / (2 * h) for e in eye])
    np.testing.assert_allclose(d.grad, g_fd, rtol=0, atol=1e-6 * np.abs(g_fd).max())
    # the noise's own share of the gradient is not negligible (R depends on q)
    iso = Engine(_iso(), m, C.D).derivatives(x, 1).grad
    assert np.abs(iso - d.grad).max() > 1e-2 * np.abs(g_fd).max()
    H_fd = np.array([(eng.derivatives(x + h * e, 1).grad - eng.derivatives(x - h * e, 1).grad) / (2 * h)
                     for e in eye[:8]])
    np.testing.assert_allclose(d.hess[:8], H_fd, rtol=0, atol=1e-5 * np.abs(H_fd).max())


def test_kernel_cache_key_includes_the_noise(ur5t) -> None:
    from optdesign.models.base import model_fingerprint

    moved = _model(markers_m=[[0.05, 0.0, 0.03]], tracker_position_m=[2.5, 0.3, 0.41])
    assert model_fingerprint(ur5t) != model_fingerprint(moved) != model_fingerprint(_iso())


# -- 3. the design methods run on it, and their efficiencies are at most 1 ------------------------------
def _arm3(tracker=(1.0, 0.3, 0.6), noise="tracker"):
    from optdesign.models import Measurement
    from optdesign.models.dh import dh_model
    from optdesign.models.identifiability import identifiable_model

    meas = (Measurement(markers=[[0.05, 0.0, 0.03]], noise_model="tracker", distance_std_m=DIST,
                        transverse_std_m=TRANS, tracker_position_m=tracker)
            if noise == "tracker" else Measurement(markers=[[0.05, 0.0, 0.03]], noise_std_m=TRANS[0]))
    return identifiable_model(dh_model([0.0, 0.4, 0.3], [np.pi / 2, 0.0, 0.0], [0.3, 0.0, 0.0],
                                       measurement=meas, name="arm3"))


@pytest.fixture(scope="module")
def arm3t():
    return _arm3()


@pytest.mark.parametrize("method", ["nlp", "exchange", "relax", "auto"])
def test_design_methods_with_tracker_noise(method, arm3t) -> None:
    opts = {"effort": 0} if method == "auto" else {"n_candidates": 300} if method != "nlp" else {}
    res = optdesign.design(arm3t, 8, method=method, seed=0, **opts)
    ev = optdesign.evaluate(arm3t, res.plan)  # against the bound certified for 8 poses
    M = _independent_information(arm3t, res.plan.q, (1.0, 0.3, 0.6))
    assert ev.log_det == pytest.approx(np.linalg.slogdet(M)[1], abs=1e-4)
    assert ev.d_efficiency is not None and ev.d_efficiency <= 1 + 1e-9
    if ev.a_efficiency is not None:
        assert ev.a_efficiency <= 1 + 1e-9
    # the tracker-aware plan beats the isotropic model's plan under the tracker noise
    if method == "nlp":
        iso = optdesign.design(_arm3(noise="iso"), 8, method="nlp", seed=0)
        assert ev.log_det >= optdesign.evaluate(arm3t, iso.plan.q, bounds=None).log_det - 1e-6


# -- 4. Monte-Carlo with the anisotropic noise reproduces the predicted std ---------------------------
def test_simulate_draws_the_anisotropic_noise() -> None:
    model = _arm3()
    q = model.random_poses(20, np.random.default_rng(5))
    # deviations of 20 um / 20 urad: the linear regime, where the predicted covariance is exact
    # (and the least squares converge in a few steps)
    res = simulate(model, q, runs=200, seed=1, n_jobs=1, workspace=10,
                   deviation_std={"length": 2e-5, "angle": 2e-5})
    ev = optdesign.evaluate(model, q, bounds=None)
    np.testing.assert_allclose(res.predicted_std, ev.std, rtol=1e-12)
    # each empirical std within 4 sd (1 / sqrt(2 N) = 5 %) of the prediction, their mean within 5 %
    assert np.all(np.abs(res.ratio - 1.0) < 0.2)
    assert np.mean(res.ratio) == pytest.approx(1.0, rel=0.05)
    # whitened errors C^{-1/2} e are N(0, I): their mean square over 200 x p draws is 1 within
    # sqrt(2 / (200 p)) ~ 2.7 % (1 sd)
    L = np.linalg.cholesky(np.linalg.inv(ev.covariance))
    assert np.mean((res.errors @ L) ** 2) == pytest.approx(1.0, rel=0.05)
    # the same errors against the isotropic prediction at the transverse std at range 0: far off
    iso = optdesign.evaluate(_arm3(noise="iso"), q, bounds=None)
    Li = np.linalg.cholesky(np.linalg.inv(iso.covariance))
    assert np.mean((res.errors @ Li) ** 2) > 1.5


# -- several stations ------------------------------------------------------------------------------------
STATIONS = ([1.0, 0.3, 0.6], [-0.6, 0.9, 0.4])


def _arm3_two(stations=STATIONS):
    from optdesign.models import Measurement
    from optdesign.models.dh import dh_model

    meas = Measurement(markers=[[0.05, 0.0, 0.03]], noise_model="tracker", distance_std_m=DIST,
                       transverse_std_m=TRANS, tracker_position_m=stations)
    return dh_model([0.0, 0.4, 0.3], [np.pi / 2, 0.0, 0.0], [0.3, 0.0, 0.0], measurement=meas, name="arm3s")


def _info_with_stations(model, q, assign):
    """sum J^T R^-1 J for a given station per pose: J of the chain by central differences of the
    positions, the station's 6 columns of its frame error written here (-I, [x - t]_x)."""
    S = len(STATIONS)
    chain = model.n_params - 6 * (S - 1)
    M = np.zeros((model.n_params, model.n_params))
    h = 1e-6
    y0 = model.measure(q)
    for k in range(q.shape[0]):
        J = np.zeros((3, model.n_params))
        for i in range(chain):
            e = np.zeros(model.n_params)
            e[i] = h
            # the chain's columns do not depend on the station: difference the positions seen from
            # the first one (no station parameter moves)
            J[:, i] = (model.measure(q[k:k + 1], e) - model.measure(q[k:k + 1], -e))[0] / (2 * h)
        s = assign[k]
        x, t = y0[k], np.asarray(STATIONS[s])
        if s > 0:
            d = x - t
            c = chain + 6 * (s - 1)
            J[:, c:c + 3] = -np.eye(3)
            J[:, c + 3:c + 6] = np.array([[0, -d[2], d[1]], [d[2], 0, -d[0]], [-d[1], d[0], 0]])
        u = (x - t) / np.linalg.norm(x - t)
        rho = np.linalg.norm(x - t)
        sr, st = DIST[0] + DIST[1] * rho, TRANS[0] + TRANS[1] * rho
        Rinv = np.eye(3) / st ** 2 + (1 / sr ** 2 - 1 / st ** 2) * np.outer(u, u)
        M += J.T @ Rinv @ J
    return M


def test_two_stations_information_and_frame_parameters() -> None:
    model = _arm3_two()
    assert model.param_names[-6:] == ("station2_dx", "station2_dy", "station2_dz",
                                      "station2_drx", "station2_dry", "station2_drz")
    q = model.random_poses(16, np.random.default_rng(7))
    near = np.argmin([np.linalg.norm(model.measure(q) - np.asarray(t), axis=1) for t in STATIONS], axis=0)
    assert 0 < near.sum() < q.shape[0]       # both stations measure some poses
    B = model.weighted_jacobian(q)
    M = _info_with_stations(model, q, near)
    np.testing.assert_allclose(np.einsum("kri,krj->ij", B, B), M, rtol=1e-5, atol=1e-6 * np.abs(M).max())
    # the analytic Jacobian (with the station columns) against central differences of measure
    from optdesign.models.base import finite_difference_jacobian
    np.testing.assert_allclose(model.jacobian(q), finite_difference_jacobian(model, q), atol=1e-8)


def test_two_stations_symbolic_matches_numpy() -> None:
    ca = pytest.importorskip("casadi")
    model = _arm3_two()
    qs = ca.SX.sym("q", 3)
    f = ca.Function("f", [qs], [model.symbolic_weighted_jacobian(qs)])
    q = model.random_poses(10, np.random.default_rng(8))
    B = model.weighted_jacobian(q)
    for k in range(10):
        np.testing.assert_allclose(np.asarray(f(q[k])), B[k], rtol=1e-9, atol=1e-9 * np.abs(B).max())


def test_station_choice_against_brute_force() -> None:
    # Every assignment of the 2 stations to 9 poses (512), with the station frames identified:
    # the model's information is the one of the nearest-station assignment, and the report's
    # per-station log det shares are those of the brute-force sums.
    import itertools

    from optdesign._stations import station_report
    from optdesign.models.identifiability import identifiable_model

    model = _arm3_two()
    ident = identifiable_model(model)
    idx = np.asarray(ident.report.base_index)
    assert set(range(model.n_params - 6, model.n_params)) <= set(idx.tolist())  # frames identifiable
    q = model.random_poses(9, np.random.default_rng(11))

    # Each pose's information from each station, once: an assignment's is their sum.
    per = {(k, s): _info_with_stations(model, q[k:k + 1], np.array([s])) for k in range(9) for s in range(2)}

    def log_det(qq, a):
        rows = [int(np.flatnonzero((q == row).all(axis=1))[0]) for row in qq]
        M = sum(per[k, int(s)] for k, s in zip(rows, a))
        sign, ld = np.linalg.slogdet(M[np.ix_(idx, idx)])
        return ld if sign > 0 else -np.inf

    B = ident.weighted_jacobian(q)
    ld_model = np.linalg.slogdet(np.einsum("kri,krj->ij", B, B))[1]
    lds = {a: log_det(q, a) for a in itertools.product(range(2), repeat=9)}
    near = tuple(int(v) for v in np.argmin(
        [np.linalg.norm(model.measure(q) - np.asarray(t), axis=1) for t in STATIONS], axis=0))
    assert ld_model == pytest.approx(lds[near], abs=1e-6)
    assert ld_model <= max(lds.values()) + 1e-9
    rep = station_report(ident, q)
    assert [r["poses"] for r in rep] == [near.count(0), near.count(1)]
    for r in rep:
        kept = [k for k in range(9) if near[k] != r["station"] - 1]
        ldk = log_det(q[kept], np.array(near)[kept]) if kept else -np.inf
        expected = ld_model - ldk if np.isfinite(ldk) else np.inf
        assert r["log_det_contribution"] == pytest.approx(expected, abs=1e-5)


def _two_station_cell_cfg():
    cfg = _cfg("ur5-cell", markers_m=[[0.08, 0.0, 0.06]])
    first = cfg["constraints"].pop("tracker")
    cfg["constraints"]["tracker"] = [first, dict(first, position_m=[0.6, 2.2, 0.4])]
    return cfg


def test_cell_checks_each_pose_from_its_nearest_station() -> None:
    from dataclasses import replace

    cfg = _two_station_cell_cfg()
    model = robot_from_dict(cfg, Path(example_path("ur5-cell")).parent, "two")
    cell = model.cell
    assert len(cell.stations) == 1
    np.testing.assert_array_equal(model.noise_model.stations, [cell.tracker.position, cell.stations[0].position])
    q = model.random_poses(300, np.random.default_rng(9))
    one = [replace(cell, stations=()), replace(cell, tracker=cell.stations[0], stations=())]
    near = model.full.noise_model.assign(model.measure(q).reshape(-1, 1, 3))
    expected = np.where(near == 0, one[0].feasible(model, q), one[1].feasible(model, q))
    got = cell.feasible(model, q)
    np.testing.assert_array_equal(got, expected)
    assert got.sum() > one[0].feasible(model, q).sum()   # the second station sees poses the first cannot


ARM3_TOML = """[robot]
name = "arm3s"
kind = "dh"
a_m = [0.0, 0.4, 0.3]
alpha_deg = [90, 0, 0]
d_m = [0.3, 0.0, 0.0]
[measurement]
markers_m = [[0.05, 0.0, 0.03]]
noise_model = "tracker"
distance_std_m = [1e-5, 3e-7]
transverse_std_m = [1.5e-5, 6e-6]
tracker_position_m = [[1.0, 0.3, 0.6], [-0.6, 0.9, 0.4]]
"""


def test_cli_evaluate_prints_the_stations(tmp_path, capsys, monkeypatch) -> None:
    import json

    import optdesign._certified_bounds as cb

    monkeypatch.setattr(cb, "certified_bounds", lambda *a, **k: None)  # the bound is not under test
    from optdesign._stations import station_report
    from optdesign.cli import main

    robot = tmp_path / "arm3s.toml"
    robot.write_text(ARM3_TOML)
    model = optdesign.load_robot(robot)
    assert model.noise_model.n_stations == 2 and "station2_drz" in model.param_names
    q = model.random_poses(16, np.random.default_rng(7))
    optdesign.Plan(q, model.joint_names).to_csv(tmp_path / "plan.csv")
    assert main(["evaluate", str(robot), "--plan", str(tmp_path / "plan.csv"), "--json"]) == 0
    d = json.loads(capsys.readouterr()[0])
    rep = station_report(model, q)
    assert [r["poses"] for r in d["stations"]] == [r["poses"] for r in rep]
    assert sum(r["poses"] for r in rep) == 16 and min(r["poses"] for r in rep) > 0
    for got, want in zip(d["stations"], rep):
        if np.isfinite(want["log_det_contribution"]):
            assert got["log_det_contribution"] == pytest.approx(want["log_det_contribution"], rel=1e-9)
    assert main(["evaluate", str(robot), "--plan", str(tmp_path / "plan.csv")]) == 0
    out = capsys.readouterr()[0]
    assert "tracker stations" in out and "-0.6, 0.9, 0.4" in out


def test_position_error_leaves_the_station_frames_out() -> None:
    # rho(q) is the robot's error after calibration: sqrt(J_r C_rr J_r^T) over the robot's
    # parameters only, whichever station would see q; the task criterion I likewise.
    from optdesign.evaluation import position_error_rms
    from optdesign.task import task_criterion

    model = _arm3_two()
    from optdesign.models.identifiability import identifiable_model
    ident = identifiable_model(model)
    q = ident.random_poses(16, np.random.default_rng(7))
    cov = optdesign.evaluate(ident, q, bounds=None).covariance
    robot = np.array([not n.startswith("station") for n in ident.param_names])
    assert robot.sum() == ident.n_params - 6
    wq = ident.random_poses(50, np.random.default_rng(8))
    h = 1e-6
    J = np.empty((50, 3, ident.n_params))
    for i in range(ident.n_params):
        e = np.zeros(ident.n_params)
        e[i] = h
        J[:, :, i] = (ident.measure(wq, e * robot) - ident.measure(wq, -e * robot)) / (2 * h)
    rho = np.sqrt(np.einsum("kri,ij,krj->k", J, cov, J))
    np.testing.assert_allclose(position_error_rms(ident, cov, wq), rho, rtol=1e-6)
    W = task_criterion(ident, wq).W
    np.testing.assert_allclose(W, np.einsum("kri,krj->ij", J, J) / 50, rtol=1e-6, atol=1e-9)


def test_poses_picture_draws_every_station(tmp_path) -> None:
    from optdesign.plot import plot_poses

    model = robot_from_dict(_two_station_cell_cfg(), Path(example_path("ur5-cell")).parent, "two")
    q = model.cell.sample_feasible(model, 16, np.random.default_rng(1))
    pic = plot_poses(model, optdesign.Plan(q, model.joint_names), tmp_path / "two.png")
    ax = pic.figure.axes[0]
    stars = [np.ravel(ln.get_data_3d()) for ln in ax.lines if ln.get_marker() == "*"]
    for t in (model.cell.tracker.position, model.cell.stations[0].position):
        assert any(np.allclose(s, t) for s in stars)
    assert "  station 2" in [t.get_text() for t in ax.texts]
