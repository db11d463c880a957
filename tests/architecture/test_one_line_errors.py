"""Bad input that used to end in a traceback or a misleading message: one InvalidInputError line.

For each case the API raises :class:`InvalidInputError` with a one-line message naming the
problem, and the CLI (where the input can come from the command line) exits 2 with exactly
one stderr line and no traceback.
"""

from __future__ import annotations

import numpy as np
import pytest

from optdesign import design, evaluate, load_example, load_plan, load_robot, select, select_continuous
from optdesign.cli import main
from optdesign.errors import InvalidInputError
from optdesign.evaluation import finite_blocks
from optdesign.io import example_path

def cli_one_line(argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    try:
        code = main(argv)
    except SystemExit as e:
        code = int(e.code or 0)
    out, err = capsys.readouterr()
    assert code == 2, (code, out, err)
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    return err


def api_one_line(fn, *args, **kwargs) -> str:  # noqa: ANN001
    with pytest.raises(InvalidInputError) as e:
        fn(*args, **kwargs)
    msg = str(e.value)
    assert msg and "\n" not in msg
    return msg


def planar_file(tmp_path, lengths: str, noise: str = "1e-4") -> str:
    path = tmp_path / "r.toml"
    path.write_text(f'[robot]\nname = "r"\nkind = "planar"\nlink_lengths_m = {lengths}\n'
                    f'[measurement]\nnoise_std_m = {noise}\n')
    return str(path)


def ur5_variant(tmp_path, old: str, new: str) -> str:
    text = example_path("ur5").read_text()
    assert old in text
    path = tmp_path / "ur5.toml"
    path.write_text(text.replace(old, new))
    return str(path)


# -- numbers far off a robot's scale ------------------------------------------------------------
def test_planar_1e308_links(tmp_path, capsys) -> None:
    path = planar_file(tmp_path, "[1e308, 1e308]")
    assert "MAX_LENGTH_M" in api_one_line(load_robot, path)
    assert "MAX_LENGTH_M" in cli_one_line(["solve", path, "--poses", "4"], capsys)


def test_planar_1e_320_noise(tmp_path, capsys) -> None:
    path = planar_file(tmp_path, "[1.0, 1.0]", "1e-320")
    assert "MIN_NOISE_STD_M" in api_one_line(load_robot, path)
    assert "MIN_NOISE_STD_M" in cli_one_line(["solve", path, "--poses", "4"], capsys)


def test_planar_lengths_and_noise_at_the_limits_still_load(tmp_path) -> None:
    from optdesign import limits

    model = load_robot(planar_file(tmp_path, f"[{limits.MAX_LENGTH_M}, 1.0]", f"{limits.MIN_NOISE_STD_M}"))
    q = model.random_poses(8, np.random.default_rng(0))
    assert np.all(np.isfinite(evaluate(model, q).std))  # the limits keep the numbers finite


def test_dh_1e308_links(tmp_path, capsys) -> None:
    path = ur5_variant(tmp_path, "a_m = [0.0, -0.425,", "a_m = [0.0, -1e308,")
    assert "MAX_LENGTH_M" in api_one_line(load_robot, path)
    assert "MAX_LENGTH_M" in cli_one_line(["solve", path, "--poses", "12"], capsys)


def test_dh_1e_320_noise(tmp_path, capsys) -> None:
    path = ur5_variant(tmp_path, "noise_std_m = 5e-5", "noise_std_m = 1e-320")
    assert "MIN_NOISE_STD_M" in api_one_line(load_robot, path)
    assert "MIN_NOISE_STD_M" in cli_one_line(["solve", path, "--poses", "12"], capsys)


def test_finite_blocks_rejects_overflowing_blocks() -> None:
    B = np.random.default_rng(0).standard_normal((20, 2, 3))
    assert finite_blocks(B, "r", "select") is B
    assert "overflow" in api_one_line(finite_blocks, B * 1e200, "r", "select")
    assert "not finite" in api_one_line(finite_blocks, B * np.inf, "r", "select")


def test_evaluate_rejects_a_non_finite_jacobian(paper6, paper6_plan, monkeypatch) -> None:
    # A model whose weighted Jacobian overflows (what 1e308 m links did) fails in one line.
    monkeypatch.setattr(type(paper6), "weighted_jacobian", lambda self, q: np.full((len(q), 2, 12), np.inf))
    assert "not finite" in api_one_line(evaluate, paper6, paper6_plan)


# -- wrong types at the entry points -----------------------------------------------------------
def test_load_robot_of_an_int() -> None:
    # (No CLI case: the command line always gives a string.)
    assert "load_robot" in api_one_line(load_robot, 3)


def test_load_plan_of_none() -> None:
    assert "load_plan" in api_one_line(load_plan, None)


def test_evaluate_takes_an_example_name_and_a_plan_name(capsys) -> None:
    by_name = evaluate("paper-6dof", "paper-6dof-eq10")
    direct = evaluate(load_example("paper-6dof"), load_plan("paper-6dof-eq10"))
    assert by_name.log_det == direct.log_det
    # A robot and a plan that do not match: one line, not an AttributeError.
    assert "evaluate" in api_one_line(evaluate, "ur5", load_plan("paper-6dof-eq10"))
    cli_one_line(["evaluate", "--example", "ur5", "--plan", "paper-6dof-eq10"], capsys)


def test_evaluate_of_a_non_model() -> None:
    assert "'robot' parameter of evaluate" in api_one_line(evaluate, 3, np.zeros((4, 2)))


# -- select on bad numbers -----------------------------------------------------------------------
def _jac(q: np.ndarray) -> np.ndarray:
    q = np.atleast_2d(q)
    return np.stack([np.cos(q[:, 0]), np.sin(q[:, 1]), np.ones(len(q))], axis=-1)[:, None, :]


def test_select_continuous_jac_fn_returning_nan() -> None:
    msg = api_one_line(select_continuous, lambda q: _jac(q) * np.nan, [-1, -1], [1, 1], 4)
    assert "jac_fn" in msg and ("NaN" in msg or "finite" in msg)


def test_select_continuous_jac_fn_changing_shape() -> None:
    calls = [0]

    def jac(q: np.ndarray) -> np.ndarray:
        calls[0] += 1
        return _jac(q) if calls[0] < 3 else _jac(q)[..., :2]

    msg = api_one_line(select_continuous, jac, [-1, -1], [1, 1], 4)
    assert "jac_fn" in msg and "shape" in msg


def test_select_blocks_scaled_by_1e200() -> None:
    # Rescaled inside (a common factor does not change the design): the same choice, and
    # the value of the scaled information, log det(1e400 M) = log det M + p log(1e400).
    B = np.random.default_rng(0).standard_normal((50, 1, 4))
    a, b = select(B, 6, seed=0), select(B * 1e200, 6, seed=0)
    assert np.array_equal(a.indices, b.indices)
    assert b.value == pytest.approx(a.value + 4 * 400 * np.log(10.0), rel=1e-12)
    # The A-value 1e-400 times that of B is below the smallest float: one line that says so.
    msg = api_one_line(select, B * 1e200, 6, "A")
    assert "rank 0" not in msg and "A-value" in msg


# -- messages that said the wrong thing ------------------------------------------------------------
def test_noise_std_triple_is_named_as_x_y_z(tmp_path, capsys) -> None:
    path = ur5_variant(tmp_path, "noise_std_m = 5e-5", "noise_std_m = [5e-5, 5e-5]")
    for msg in (api_one_line(load_robot, path), cli_one_line(["evaluate", path, "--plan", "x.csv"], capsys)):
        assert "one per joint" not in msg and "x, y, z" in msg


def test_marker_triple_is_named_as_x_y_z(tmp_path, capsys) -> None:
    path = ur5_variant(tmp_path, "markers_m = [[0.05, 0.0, 0.03]]", "markers_m = [[0.05, 0.0]]")
    for msg in (api_one_line(load_robot, path), cli_one_line(["evaluate", path, "--plan", "x.csv"], capsys)):
        assert "one per joint" not in msg and "x, y, z" in msg


def test_design_still_works_on_the_examples() -> None:
    # The new checks leave good input alone (a guard against over-eager limits).
    res = design(load_example("paper-2dof"), poses=4, method="exchange", seed=0)
    assert res.plan is not None and res.plan.n_poses == 4
