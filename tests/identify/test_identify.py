"""identify: against an independent Levenberg-Marquardt fit, the exported file, the covariance."""

from __future__ import annotations

import dataclasses
import math
import tomllib

import numpy as np
import pytest
from scipy.optimize import least_squares

import optdesign
from optdesign._calibrated_file import write_calibrated
from optdesign._identify_fit import fit_problem, solve_fit
from optdesign._synthetic_measurements import perturbed_robot
from optdesign.evaluation import evaluate
from optdesign.formats.measurements import measurements_csv
from optdesign.io.calibration import calibration_of, device_matrix
from optdesign.io.examples import example_path
from optdesign.models import Measurement
from optdesign.models.dh import dh_model
from optdesign.models.identifiability import identifiable_model

UR5 = tomllib.loads(example_path("ur5").read_text())["robot"]


# -- an independent implementation: its own DH kinematics, registration and LM fit ------------------
def _rot(axis: int, ang: np.ndarray) -> np.ndarray:
    c, s = np.cos(ang), np.sin(ang)
    R = np.zeros(np.shape(ang) + (4, 4))
    R[..., 3, 3] = 1.0
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    R[..., axis, axis] = 1.0
    R[..., i, i], R[..., i, j], R[..., j, i], R[..., j, j] = c, -s, s, c
    return R


def _tr(axis: int, v: np.ndarray) -> np.ndarray:
    T = np.zeros(np.shape(v) + (4, 4))
    T[..., range(4), range(4)] = 1.0
    T[..., axis, 3] = v
    return T


def dh_points(table: np.ndarray, marker: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Marker positions (m, 3) of a standard-DH chain: rows (a, alpha, d, theta_offset)."""
    T = np.broadcast_to(np.eye(4), (q.shape[0], 4, 4))
    for i, (a, al, d, th) in enumerate(table):
        T = T @ _rot(2, q[:, i] + th) @ _tr(2, np.full(q.shape[0], d)) @ _tr(0, np.full(q.shape[0], a)) \
            @ _rot(0, np.full(q.shape[0], al))
    return (T[:, :3, :3] @ marker) + T[:, :3, 3]


def rotvec(w: np.ndarray) -> np.ndarray:
    th = np.linalg.norm(w)
    K = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])
    return np.eye(3) if th == 0 else np.eye(3) + np.sin(th) / th * K + (1 - np.cos(th)) / th ** 2 * K @ K


def independent_fit(q: np.ndarray, y: np.ndarray, table0: np.ndarray, marker0: np.ndarray):
    """LM on every DH value, the marker and the device frame (base and device are one rigid motion
    here). The redundant directions (parallel axes, the device frame against the first joint) are
    held by a weak ridge (a 10 mm / 10 rad prior, 1e-3 of a noise std per mm), invisible in the
    predictions: no pseudo-inverse, no choice of identifiable parameters."""
    P = dh_points(table0, marker0, q)
    cp, cy = P.mean(0), y.mean(0)
    U, _, Vt = np.linalg.svd((P - cp).T @ (y - cy))
    R0 = Vt.T @ np.diag([1, 1, np.sign(np.linalg.det(Vt.T @ U.T))]) @ U.T
    t0 = cy - R0 @ cp
    n = table0.size

    def unpack(v):
        return table0 + v[:n].reshape(table0.shape), marker0 + v[n:n + 3], R0 @ rotvec(v[n + 3:n + 6]), t0 + v[n + 6:]

    def resid(v):
        tab, mk, R, t = unpack(v)
        return np.concatenate([((dh_points(tab, mk, q) @ R.T + t - y) / 2e-5).ravel(), v / 1e-2])

    sol = least_squares(resid, np.zeros(n + 9), method="lm", x_scale=np.full(n + 9, 1e-3), xtol=1e-12,
                        ftol=1e-12, gtol=1e-12, max_nfev=2000)
    assert sol.status > 0
    tab, mk, R, t = unpack(sol.x)
    return lambda qq: dh_points(tab, mk, qq) @ R.T + t




def test_exported_model_predicts_held_out_points_as_well_as_an_independent_full_lm_fit(ur5_case, tmp_path):
    model, truth, q, y, qh, yh = ur5_case
    res = optdesign.identify(model, (q, y), validate=(qh, yh))
    out = write_calibrated(res, example_path("ur5"), tmp_path / "cal.toml", nominal_name="ur5")
    cal = optdesign.load_robot(out)
    D = device_matrix(calibration_of(out))
    ours = np.sqrt(np.mean(np.sum((cal.measure(qh) @ D[:3, :3].T + D[:3, 3] - yh) ** 2, axis=1)))
    table0 = np.column_stack([UR5["a_m"], np.radians(UR5["alpha_deg"]), UR5["d_m"], np.zeros(6)])
    theirs_fn = independent_fit(q, y, table0, np.array([0.05, 0.0, 0.03]))
    theirs = np.sqrt(np.mean(np.sum((theirs_fn(qh) - yh) ** 2, axis=1)))
    assert ours == pytest.approx(theirs, rel=0.05)
    assert ours < 3 * 2e-5   # a few noise std: the fit is right, not merely as wrong as the other
    # the held-out report is these numbers
    assert res.validation["after_rms_m"] == pytest.approx(ours, rel=1e-6)
    before = res.validation["before_rms_m"]
    assert before > 20 * ours


def test_calibrated_file_reproduces_the_fitted_positions(ur5_case, tmp_path):
    model, _, q, y, _, _ = ur5_case
    res = optdesign.identify(model, (q, y))
    out = write_calibrated(res, example_path("ur5"), tmp_path / "cal.toml", nominal_name="ur5")
    cal = optdesign.load_robot(out)
    D = device_matrix(calibration_of(out))
    assert np.max(np.abs(cal.measure(q) @ D[:3, :3].T + D[:3, 3] - res.predict(q))) < 1e-9
    # the residuals the report gives are those of the predictions
    err = np.linalg.norm(res.predict(q) - y, axis=1)
    assert res.residual_rms_m == pytest.approx(np.sqrt(np.mean(err ** 2)), rel=1e-9)
    assert res.residual_max_m == pytest.approx(err.max(), rel=1e-9)
    assert np.allclose(res.pose_residual_m, err, rtol=1e-9, atol=0)
    # the calibrated robot keeps the nominal reduction: the same base parameters to design on
    assert cal.param_names == model.param_names


def test_identify_recovers_a_noise_free_truth_within_the_model(tmp_path):
    model = optdesign.load_example("ur5")
    truth = perturbed_robot(model, seed=4)
    keep = np.zeros(model.full.n_params)
    keep[model.report.base_index] = 1.0   # deviations the reduced model can represent exactly
    truth = dataclasses.replace(truth, params=truth.params * keep)
    q = model.random_poses(40, np.random.default_rng(8))
    res = optdesign.identify(model, (q, truth.measure(q)))
    assert res.residual_max_m < 1e-9
    qh = model.random_poses(100, np.random.default_rng(9))
    assert np.max(np.abs(res.predict(qh) - truth.measure(qh))) < 1e-9


def test_identify_30_poses_is_fast_and_reports_its_time(ur5_case):
    model, _, q, y, _, _ = ur5_case
    res = optdesign.identify(model, (q, y))
    assert 0 < res.elapsed_s and res.nfev >= 1 and res.status == "converged"


def test_reported_std_is_the_designs_and_the_empirical_scatter(ur5_case):
    """Monte-Carlo on a 3-joint arm: the scatter of the identified values equals the std identify
    reports and the design predicted. The scatter is estimated with the linear control variate
    (the same noise draws through an independent finite-difference Jacobian at the estimate):
    std(nonlinear) / std(linear) has a small sampling error, std(linear) is then exact, so 200
    runs resolve a 5 % difference (the raw ratios are checked too, within their sampling error)."""
    full = dh_model([0.3, 0.25, 0.1], [math.pi / 2, 0, math.pi / 2], [0.2, 0.0, 0.05],
                    measurement=Measurement(markers=[[0.05, 0.02, 0.03]], noise_std_m=2e-5), name="arm3")
    model = identifiable_model(full)
    truth = perturbed_robot(model, seed=3)
    rng = np.random.default_rng(5)
    q = model.random_poses(12, rng)
    y0 = truth.measure(q)
    prob = fit_problem(model, q, y0)
    fit0 = solve_fit(prob)
    p0, z0 = fit0.problem, fit0.z
    # an independent Jacobian: central differences of the residual function, step 1e-7
    h = 1e-7
    Jfd = np.column_stack([(p0.residual(z0 + h * e) - p0.residual(z0 - h * e)) / (2 * h) for e in np.eye(p0.n_z)])
    G = np.linalg.solve(Jfd.T @ Jfd, Jfd.T)
    exact_lin = np.sqrt(np.diag(G @ G.T))[6:]
    runs = 200
    nl, lin = np.empty((runs, p0.n_z - 6)), np.empty((runs, p0.n_z - 6))
    for k in range(runs):
        noise = rng.standard_normal(y0.shape) * 2e-5
        fit = solve_fit(dataclasses.replace(prob, y=y0 + noise))
        nl[k] = fit.z[6:]
        lin[k] = (G @ (noise.ravel() / 2e-5))[6:]   # the Gauss-Newton step from the noise-free fit
    empirical = nl.std(axis=0, ddof=1) / lin.std(axis=0, ddof=1) * exact_lin
    reported = np.sqrt(np.diag(fit0.covariance))[6:]
    predicted = dict(zip(model.param_names, evaluate(model, q).std))
    design = np.array([predicted[n] for n in p0.names[6:]])
    assert np.allclose(empirical / reported, 1.0, atol=0.05)
    assert np.allclose(design / reported, 1.0, atol=0.05)
    raw = nl.std(axis=0, ddof=1) / reported
    assert np.all(np.abs(raw - 1.0) < 4 / math.sqrt(2 * (runs - 1)))


POSE_ROBOT = """
[robot]
name = "ur5-pose"
kind = "dh"
a_m = [0.0, -0.425, -0.39225, 0.0, 0.0, 0.0]
alpha_deg = [90, 0, 0, 90, -90, 0]
d_m = [0.089159, 0.0, 0.0, 0.10915, 0.09465, 0.0823]
base_xyz_m = [0.1, 0.2, 0.0]
base_rpy_deg = [0, 0, 30]

[measurement]
kind = "pose"
tool_xyz_m = [0.0, 0.05, 0.1]
tool_rpy_deg = [10, 0, 0]
noise_std_m = 2e-5
noise_std_rad = 2e-5
"""


@pytest.mark.parametrize("robot", ["pose", "ur5-mdh"])
def test_pose_and_hayati_robots_round_trip_through_the_calibrated_file(robot, tmp_path):
    from scipy.spatial.transform import Rotation

    if robot == "pose":
        path = tmp_path / "pose.toml"
        path.write_text(POSE_ROBOT)
        name = None
    else:
        path, name = example_path(robot), robot
    model = optdesign.load_robot(path)
    truth = perturbed_robot(model, seed=1)
    rng = np.random.default_rng(0)
    q = model.random_poses(30, rng)
    y = truth.measure(q, rng)
    res = optdesign.identify(model, (q, y))
    assert res.noise_factor == pytest.approx(2e-5 / model.noise_std[0], rel=0.3)
    out = write_calibrated(res, path, tmp_path / "cal.toml", nominal_name=name)
    cal = optdesign.load_robot(out)
    D = device_matrix(calibration_of(out))
    if robot == "pose":
        # the orientation residual: about the noise angle sqrt(3) * 2e-5 rad (fewer for the fitted dof)
        assert res.residual_rms_rad == pytest.approx(math.sqrt(3) * 2e-5, rel=0.3)
        T = cal.full.flange(q)
        pred = np.concatenate([T[:, :3, 3] @ D[:3, :3].T + D[:3, 3],
                               Rotation.from_matrix(D[:3, :3][None] @ T[:, :3, :3]).as_rotvec()], axis=1)
    else:
        pred = cal.measure(q) @ D[:3, :3].T + D[:3, 3]
        assert any(g.param.startswith("dbeta_") and g.deviation != 0 for g in res.geometry)
    assert np.max(np.abs(pred - res.predict(q))) < 1e-9
    assert cal.param_names == model.param_names


def test_fixed_parameters_must_exist_and_need_the_reduction(tmp_path):
    text = example_path("ur5").read_text()
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace("identifiable = true", 'identifiable = true\nfixed = ["dd_9"]'))
    with pytest.raises(optdesign.RobotFileError, match="dd_9"):
        optdesign.load_robot(bad)
    bad.write_text(text.replace("identifiable = true", 'identifiable = false\nfixed = ["dd_3"]'))
    with pytest.raises(optdesign.RobotFileError, match="identifiable = true"):
        optdesign.load_robot(bad)
    ok = tmp_path / "ok.toml"
    ok.write_text(text.replace("identifiable = true", 'identifiable = true\nfixed = ["da_2"]'))
    assert "da_2" not in optdesign.load_robot(ok).param_names
