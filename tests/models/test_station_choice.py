"""The tracker station chosen by the design, against brute force and an independent information.

Truths: every assignment of 2 stations to 9 poses (512) and every choice of k (pose, station)
pairs among 12 (C(12, 8) = 495), each information matrix summed from the per-pose
sum J^T R^-1 J written in the tracker-noise tests (J by central differences, the station
frame columns and R written there); a plan's CSV read back.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

import optdesign
from optdesign._station_choice import choose_stations, nearest_stations
from optdesign.errors import PlanError
from optdesign.models.identifiability import identifiable_model

from .test_tracker_noise import ARM3_TOML, _arm3_two, _info_with_stations


@pytest.fixture(scope="module")
def ident():
    return identifiable_model(_arm3_two())


def _per_pose(model, q):
    """Each pose's information from each station, independently: {(k, s): (p_full, p_full)}."""
    return {(k, s): _info_with_stations(model.full, q[k:k + 1], np.array([s]))
            for k in range(q.shape[0]) for s in range(2)}


def _log_det(per, idx, pairs):
    M = sum(per[k, s] for k, s in pairs)
    sign, ld = np.linalg.slogdet(M[np.ix_(idx, idx)])
    return ld if sign > 0 else -np.inf


@pytest.mark.parametrize("seed", [11, pytest.param(14, marks=pytest.mark.slow)])
def test_chosen_stations_reach_the_brute_force_best(ident, seed) -> None:
    q = ident.random_poses(9, np.random.default_rng(seed))
    per = _per_pose(ident, q)
    idx = np.asarray(ident.report.base_index)
    lds = {a: _log_det(per, idx, list(enumerate(a))) for a in itertools.product(range(2), repeat=9)}
    best = max(lds.values())
    near = tuple(int(v) for v in nearest_stations(ident, q))
    p = ident.n_params
    assert np.exp((lds[near] - best) / p) < 0.9            # the nearest rule is far from it here
    chosen = choose_stations(ident, q)
    assert lds[tuple(int(v) for v in chosen)] == pytest.approx(best, abs=1e-6)
    # evaluate of the plan with its stations is the independent sum for those stations
    ev = optdesign.evaluate(ident, optdesign.Plan(q, ident.joint_names, stations=chosen), bounds=None)
    assert ev.log_det == pytest.approx(best, abs=1e-5)
    assert ev.station_rule == "plan" and ev.stations == tuple(int(v) for v in chosen)
    # the same plan without stations falls back to the nearest station and says so
    ev0 = optdesign.evaluate(ident, optdesign.Plan(q, ident.joint_names), bounds=None)
    assert ev0.station_rule == "nearest" and ev0.log_det == pytest.approx(lds[near], abs=1e-5)


def test_candidate_pairs_against_brute_force(ident) -> None:
    # 6 candidate poses x 2 stations = 12 pairs; the plan is 8 of them (a pose may be measured
    # from both stations). exchange over the pairs against all 495 subsets.
    q = ident.random_poses(6, np.random.default_rng(3))
    per = _per_pose(ident, q)
    idx = np.asarray(ident.report.base_index)
    pairs = [(k, s) for k in range(6) for s in range(2)]
    best = max(_log_det(per, idx, sub) for sub in itertools.combinations(pairs, 8))
    res = optdesign.design(ident, 8, method="exchange", seed=0, candidates=q)
    assert res.plan.stations is not None
    got = [(int(np.flatnonzero((q == row).all(axis=1))[0]), int(s))
           for row, s in zip(res.plan.q, res.plan.stations)]
    assert len(set(got)) == 8                           # 8 distinct pairs
    assert res.evaluation.log_det == pytest.approx(_log_det(per, idx, got), abs=1e-5)
    assert res.evaluation.log_det == pytest.approx(best, abs=1e-6)
    # the bound over the pairs is proven for the given candidates, and the plan is under it
    assert res.evaluation.d_efficiency is not None and res.evaluation.d_efficiency <= 1 + 1e-9


def test_nlp_plan_gets_its_stations_chosen(ident) -> None:
    res = optdesign.design(ident, 10, method="nlp", seed=0, max_iter=3)
    s = res.plan.stations
    assert s is not None and res.evaluation.station_rule == "plan"
    q = res.plan.q
    per = _per_pose(ident, q)
    idx = np.asarray(ident.report.base_index)
    assert res.evaluation.log_det == pytest.approx(_log_det(per, idx, list(enumerate(s))), abs=1e-5)
    near = [int(v) for v in nearest_stations(ident, q)]
    assert res.evaluation.log_det >= _log_det(per, idx, list(enumerate(near))) - 1e-9


def test_station_column_round_trip_and_fallback(tmp_path, capsys, monkeypatch) -> None:
    import json

    import optdesign._certified_bounds as cb
    from optdesign.cli import main

    monkeypatch.setattr(cb, "certified_bounds", lambda *a, **k: None)  # the bound is not under test
    robot = tmp_path / "arm3s.toml"
    robot.write_text(ARM3_TOML)
    model = optdesign.load_robot(robot)
    q = model.random_poses(16, np.random.default_rng(7))
    s = choose_stations(model, q)
    plan = optdesign.Plan(q, model.joint_names, stations=s)
    for name in ("plan.csv", "plan.json"):
        plan.to_csv(tmp_path / name) if name.endswith(".csv") else plan.to_json(tmp_path / name)
        back = optdesign.load_plan(tmp_path / name)
        assert back.stations == tuple(int(v) for v in s)
        np.testing.assert_array_equal(back.q, q)
    text = (tmp_path / "plan.csv").read_text().splitlines()
    assert text[0].endswith(",station") and text[1].endswith(f",{s[0] + 1}")
    ev = optdesign.evaluate(model, tmp_path / "plan.csv", bounds=None)
    assert ev.stations == tuple(int(v) for v in s)
    assert [r["poses"] for r in ev.station_report] == [int((s == 0).sum()), int((s == 1).sum())]
    assert main(["evaluate", str(robot), "--plan", str(tmp_path / "plan.csv"), "--json"]) == 0
    d = json.loads(capsys.readouterr()[0])
    assert d["station"] == [int(v) + 1 for v in s] and d["station_rule"] == "plan"
    assert d["log_det"] == pytest.approx(ev.log_det, abs=1e-9)
    optdesign.Plan(q, model.joint_names).to_csv(tmp_path / "bare.csv")
    assert main(["evaluate", str(robot), "--plan", str(tmp_path / "bare.csv")]) == 0
    assert "each pose from its nearest (the plan names none)" in capsys.readouterr()[0]


@pytest.mark.parametrize("column, msg", [("3", "names station 3"), ("0", "whole number from 1"),
                                         ("x", "whole number from 1")])
def test_bad_station_column_is_one_line(tmp_path, column, msg) -> None:
    robot = tmp_path / "arm3s.toml"
    robot.write_text(ARM3_TOML)
    rows = "".join(f"0.{k},0.2,0.3,1\n" for k in range(8))
    (tmp_path / "p.csv").write_text("q1,q2,q3,station\n" + rows + "0.2,0.1,0.3," + column + "\n")
    with pytest.raises(PlanError, match=msg) as e:
        optdesign.evaluate(robot, tmp_path / "p.csv", bounds=None, check_limits=False)
    assert "\n" not in str(e.value)


def test_simulate_measures_each_pose_from_its_station(ident, monkeypatch) -> None:
    # Noise-free measurements taken from the chosen stations, with the second station's frame
    # moved: the fit with those stations recovers every deviation; read as if from the nearest
    # stations it does not. simulate predicts the std of the plan with its stations.
    import optdesign._certified_bounds as cb
    from optdesign.simulate import identify, simulate

    monkeypatch.setattr(cb, "certified_bounds", lambda *a, **k: None)  # the bound is not under test
    q = ident.random_poses(12, np.random.default_rng(5))
    s = choose_stations(ident, q)
    near = nearest_stations(ident, q)
    assert (s != near).any()
    true = np.random.default_rng(6).standard_normal(ident.n_params) * 1e-4
    y = ident.measure(q, true, stations=s)
    est, _, ok = identify(ident, q, y, stations=s)
    assert ok and np.abs(est - true).max() < 1e-9
    wrong, _, _ = identify(ident, q, y, stations=near)
    assert np.abs(wrong - true).max() > 1e-6
    plan = optdesign.Plan(q, ident.joint_names, stations=s)
    res = simulate(ident, plan, runs=2, seed=0, n_jobs=1, workspace=5)
    np.testing.assert_allclose(res.predicted_std, optdesign.evaluate(ident, plan, bounds=None).std, rtol=1e-12)


def test_solve_reports_each_station(tmp_path, capsys) -> None:
    # solve over (pose, station) pairs of the user's candidates: the plan file has the station
    # column, and the per-station report (text and --json) holds the independent figures.
    import json

    from optdesign._stations import station_report
    from optdesign.cli import main

    robot = tmp_path / "arm3s.toml"
    robot.write_text(ARM3_TOML)
    model = optdesign.load_robot(robot)
    optdesign.Plan(model.random_poses(20, np.random.default_rng(2)), model.joint_names).to_csv(tmp_path / "c.csv")
    args = ["solve", str(robot), "--method", "exchange", "--poses", "9", "--candidates",
            str(tmp_path / "c.csv"), "--out", str(tmp_path / "plan.csv")]
    assert main(args + ["--json"]) == 0
    d = json.loads(capsys.readouterr()[0])
    plan = optdesign.load_plan(tmp_path / "plan.csv")
    assert plan.stations is not None and d["station"] == [s + 1 for s in plan.stations]
    rep = station_report(model, plan.q, plan.stations)
    assert [r["poses"] for r in d["stations"]] == [r["poses"] for r in rep]
    assert sum(r["poses"] for r in rep) == 9
    for got, want in zip(d["stations"], rep):   # JSON has no inf: null when the rest is singular
        w = want["log_det_contribution"]
        assert got["log_det_contribution"] == (pytest.approx(w, rel=1e-6) if np.isfinite(w) else None)
    assert d["log_det"] == pytest.approx(optdesign.evaluate(model, plan, bounds=None).log_det, abs=1e-6)
    assert main(args) == 0
    out = capsys.readouterr()[0]
    assert "tracker stations:" in out and "station" in out.splitlines()[out.splitlines().index("poses (9):") + 1]


@pytest.mark.slow
@pytest.mark.parametrize("n_spots", [4, 5])
def test_station_placement_against_brute_force_over_spot_subsets(tmp_path, n_spots) -> None:
    # 4 (5) candidate spots, 2 stations: greedy + exchange over the spots (a pose design inside
    # each) reaches the best of the designs of all C(4, 2) = 6 (10) sets.
    from optdesign._station_placement import model_with_stations, place_stations

    robot = tmp_path / "arm3s.toml"
    robot.write_text(ARM3_TOML)
    spots = np.array([[1.0, 0.3, 0.6], [-0.6, 0.9, 0.4], [0.2, -1.1, 0.5], [1.2, 1.2, 1.4],
                      [-1.0, -0.4, 0.2]])[:n_spots]
    (tmp_path / "spots.csv").write_text("x_m,y_m,z_m\n" + "".join(",".join(map(str, s)) + "\n" for s in spots))
    cand = optdesign.load_robot(robot).random_poses(12, np.random.default_rng(4))
    opts = {"candidates": cand}
    got = place_stations(robot, 2, tmp_path / "spots.csv", 8, method="exchange", seed=0, **opts)
    brute = {sub: optdesign.design(model_with_stations(robot, spots[list(sub)]), 8, method="exchange",
                                   seed=0, **opts).evaluation.log_det
             for sub in itertools.combinations(range(n_spots), 2)}
    best = max(brute, key=brute.get)
    assert got.spots == best and got.result.evaluation.log_det == pytest.approx(brute[best], abs=1e-9)
    assert got.n_designs <= len(brute) + n_spots              # each set designed once at most
    np.testing.assert_allclose(got.model.noise_model.stations, spots[list(best)])
    # the plan evaluated on the placed robot is the independent figure for its stations
    ev = optdesign.evaluate(got.model, got.result.plan, bounds=None)
    assert ev.log_det == pytest.approx(brute[best], abs=1e-6) and ev.station_rule == "plan"
    assert got.lines()[0].startswith(f"tracker stations placed: spots {best[0] + 1}, {best[1] + 1}")


def test_solve_places_the_stations(tmp_path, capsys) -> None:
    # solve --stations 2 --station-candidates: the best of the 3 sets of 2 spots, the plan
    # written with its stations, the placement in the text and the JSON.
    import json

    from optdesign._station_placement import model_with_stations
    from optdesign.cli import main

    robot = tmp_path / "arm3s.toml"
    robot.write_text(ARM3_TOML)
    spots = np.array([[1.0, 0.3, 0.6], [0.2, -1.1, 0.5], [-0.6, 0.9, 0.4]])
    (tmp_path / "spots.csv").write_text("x_m,y_m,z_m\n" + "".join(",".join(map(str, s)) + "\n" for s in spots))
    cand = optdesign.load_robot(robot).random_poses(12, np.random.default_rng(4))
    optdesign.Plan(cand, ("q1", "q2", "q3")).to_csv(tmp_path / "c.csv")
    brute = {sub: optdesign.design(model_with_stations(robot, spots[list(sub)]), 8, method="exchange",
                                   seed=0, candidates=cand).evaluation.log_det
             for sub in itertools.combinations(range(3), 2)}
    best = max(brute, key=brute.get)
    args = ["solve", str(robot), "--method", "exchange", "--poses", "8", "--candidates", str(tmp_path / "c.csv"),
            "--stations", "2", "--station-candidates", str(tmp_path / "spots.csv"), "--out", str(tmp_path / "p.csv")]
    assert main(args + ["--json"]) == 0
    d = json.loads(capsys.readouterr()[0])
    assert d["placement"]["spots"] == [s + 1 for s in best]
    assert d["log_det"] == pytest.approx(brute[best], abs=1e-9)
    plan = optdesign.load_plan(tmp_path / "p.csv")
    assert plan.stations is not None
    ev = optdesign.evaluate(model_with_stations(robot, spots[list(best)]), plan, bounds=None)
    assert ev.log_det == pytest.approx(brute[best], abs=1e-5)
    assert main(args[:-2]) == 0
    assert f"tracker stations placed: spots {best[0] + 1}, {best[1] + 1}" in capsys.readouterr()[0]
    assert main(args[:-6] + ["--stations", "2"]) == 2          # one without the other: one line
    assert "go together" in capsys.readouterr()[1]
