"""identify on the paper's planar chains: 2-D measurements, a device frame in the plane."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.optimize import least_squares

import optdesign
from optdesign._synthetic_measurements import perturbed_robot
from optdesign.cli import main
from optdesign.formats.measurements import measurements_csv

SIGMA = 1e-4      # the paper's noise (paper-6dof.toml)


def planar_points(lengths: np.ndarray, offsets: np.ndarray, q: np.ndarray) -> np.ndarray:
    """The end of a planar chain, eq. (1): sum_i l_i (cos, sin)(q_1 + ... + q_i + th_i)."""
    th = np.cumsum(q, axis=1) + offsets
    return np.stack([np.cos(th) @ lengths, np.sin(th) @ lengths], axis=1)


def independent_fit(q: np.ndarray, y: np.ndarray, lengths0: np.ndarray):
    """LM on every length and link angle and a planar device frame (angle, x, y), started from a
    2-D Kabsch registration; the redundant direction (the frame's angle against all link angles)
    is held by a weak ridge (1e-3 of a noise std per 10 mrad), not by a choice of parameters."""
    n = lengths0.size
    P = planar_points(lengths0, np.zeros(n), q)
    cp, cy = P.mean(0), y.mean(0)
    u, w = P - cp, y - cy
    a0 = np.arctan2(np.sum(u[:, 0] * w[:, 1] - u[:, 1] * w[:, 0]), np.sum(u * w))

    def unpack(v):
        a = a0 + v[2 * n]
        R = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
        return lengths0 + v[:n], v[n:2 * n], R, cy - R @ cp + v[2 * n + 1:]

    def resid(v):
        ell, th, R, t = unpack(v)
        return np.concatenate([((planar_points(ell, th, q) @ R.T + t - y) / SIGMA).ravel(), v / 1e-2 * 1e-3])

    sol = least_squares(resid, np.zeros(2 * n + 3), method="lm", x_scale=np.full(2 * n + 3, 1e-3),
                        xtol=1e-12, ftol=1e-12, gtol=1e-12, max_nfev=2000)
    assert sol.status > 0
    ell, th, R, t = unpack(sol.x)
    return lambda qq: planar_points(ell, th, qq) @ R.T + t, ell, th


@pytest.mark.parametrize("robot", ["paper-6dof", "paper-2dof"])
def test_planar_identify_predicts_held_out_points_as_an_independent_fit(robot):
    model = optdesign.load_example(robot)
    truth = perturbed_robot(model, seed=4, noise_std_m=SIGMA, device_xyz_m=(1.5, -0.8, 0.0),
                            device_rpy_deg=(0, 0, 40))
    rng = np.random.default_rng(1)
    q, qh = model.random_poses(30, rng), model.random_poses(300, rng)
    y, yh = truth.measure(q, rng), truth.measure(qh)
    res = optdesign.identify(model, (q, y), validate=(qh, yh))
    assert res.status == "converged" and res.device_frame.shape == (3, 3)
    ours = np.sqrt(np.mean(np.sum((res.predict(qh) - yh) ** 2, axis=1)))
    fn, ell, th = independent_fit(q, y, np.asarray(model.link_lengths))
    theirs = np.sqrt(np.mean(np.sum((fn(qh) - yh) ** 2, axis=1)))
    assert ours == pytest.approx(theirs, rel=0.05)
    assert res.validation["after_rms_m"] == pytest.approx(ours, rel=1e-9)
    assert res.validation["before_rms_m"] > 5 * ours
    # the same geometry: every length, and the link angles relative to the first (the device
    # frame's angle takes their common part)
    g = {v.param: v for v in res.geometry}
    n = ell.size
    for i in range(n):
        assert g[f"dl_{i + 1}"].identified == pytest.approx(ell[i], abs=1e-7)
        assert g[f"dth_{i + 1}"].deviation == pytest.approx(th[i] - th[0], abs=1e-7)
    assert g["dth_1"].status == "fixed at nominal"
    # and the truth's, within the reported std
    for i in range(1, n):
        err = g[f"dth_{i + 1}"].deviation - (truth.params[n + i] - truth.params[n])
        assert abs(err) < 5 * g[f"dth_{i + 1}"].std


def test_planar_measurement_files_have_x_and_y(tmp_path, capsys):
    model = optdesign.load_example("paper-6dof")
    truth = perturbed_robot(model, seed=2, noise_std_m=SIGMA)
    rng = np.random.default_rng(3)
    q = model.random_poses(25, rng)
    meas = tmp_path / "m.csv"
    meas.write_text(measurements_csv(model.joint_names, q, truth.measure(q, rng), kind="planar",
                                     robot="paper-6dof"))
    assert meas.read_text().splitlines()[1].endswith(",x_m,y_m")
    assert main(["identify", "--example", "paper-6dof", "--measurements", str(meas), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["n_coordinates"] == 50 and set(d["device_std"]) == {"device_rz", "device_x", "device_y"}
    assert d["fixed"] == ["dth_1: dependent on the device frame"]
    out = tmp_path / "cal.toml"
    code = main(["identify", "--example", "paper-6dof", "--measurements", str(meas), "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and "planar robot file" in err and len(err.strip().splitlines()) == 1
    assert not out.exists()
    bad = tmp_path / "z.csv"
    bad.write_text(meas.read_text().replace(",x_m,y_m", ",x_m,y_m,z_m").replace("\n", "\n", 1))
    lines = meas.read_text().splitlines()
    bad.write_text("\n".join(lines[:1] + [lines[1] + ",z_m"] + [r + ",0" for r in lines[2:]]) + "\n")
    code = main(["identify", "--example", "paper-6dof", "--measurements", str(bad)])
    err = capsys.readouterr().err
    assert code == 2 and "no z_m column" in err and len(err.strip().splitlines()) == 1
