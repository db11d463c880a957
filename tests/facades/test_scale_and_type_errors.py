"""Numbers float64 cannot carry and values of the wrong type: one line of the right class, no warning.

The class behind them: a value checked finite but not in range (a std squared to zero, a speed
whose inverse overflows, a length whose square overflows) or converted with ``float()`` without
a check (complex poses kept their real part with a ComplexWarning, a string home pose).
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest

import optdesign
from optdesign import limits
from optdesign.cli import main

ROBOTS = Path(optdesign.__file__).resolve().parent / "data" / "robots"


@pytest.fixture(autouse=True)
def _warnings_are_errors():
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a numpy warning before the error fails the test
        yield


def _one_line(exc: pytest.ExceptionInfo, *words: str) -> None:
    msg = str(exc.value)
    assert "\n" not in msg and all(w in msg for w in words), msg


@pytest.mark.parametrize("std, name", [(1e-300, "MIN_PRIOR_STD"), (1e300, "MAX_PRIOR_STD")])
def test_a_prior_std_float64_cannot_invert_is_one_line(std: float, name: str) -> None:
    for prior in ({"length": std, "angle": 1e-3}, np.full(33, std)):
        with pytest.raises(optdesign.InvalidInputError) as e:
            optdesign.design("ur5", 12, method="exchange", prior_std=prior)
        _one_line(e, name, "prior_std")


def test_the_range_of_prior_stds_is_where_the_information_is_finite_and_invertible() -> None:
    # at the limits the prior's information is finite and its covariance invertible
    for std in (limits.MIN_PRIOR_STD, limits.MAX_PRIOR_STD):
        from optdesign.prior import prior_from_std

        p = prior_from_std(optdesign.load_example("paper-6dof"), np.full(12, std))
        assert np.all(np.isfinite(p.information)) and np.allclose(p.std, std)


def _with(tmp_path: Path, name: str, old: str, new: str) -> Path:
    text = (ROBOTS / "ur5-cell.toml").read_text()
    assert old in text
    path = tmp_path / name
    path.write_text(text.replace(old, new))
    return path


@pytest.mark.parametrize("old, new, words", [
    ("position_m = [2.5, 0.0, 0.4]", "position_m = [1e300, 0.0, 0.4]", ("position_m", "MAX_LENGTH_M")),
    ("point_m = [-0.35, 0.0, 0.0]", "point_m = [-1e200, 0.0, 0.0]", ("point_m", "MAX_LENGTH_M")),
    ("max_velocity_deg_s = [180, 180, 180, 180, 180, 180]",
     "max_velocity_deg_s = [1e-308, 180, 180, 180, 180, 180]", ("max_velocity_deg_s", "1e-308", "MIN_AXIS_SPEED")),
    ("measure_time_s = 2.0", "measure_time_s = 2.0\nmax_acceleration_deg_s2 = [1e-300, 1, 1, 1, 1, 1]",
     ("max_acceleration_deg_s2", "MIN_AXIS_SPEED")),
    ("noise_std_m = 5e-5", "noise_std_m = 5e-5\n[prior]\nlength_std_mm = 1e-300",
     ("length_std_mm", "MIN_PRIOR_STD")),
])
def test_a_robot_file_number_out_of_scale_is_one_line_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                                             old: str, new: str, words: tuple[str, ...]) -> None:
    path = _with(tmp_path, "r.toml", old, new)
    code = main(["solve", str(path), "--poses", "12", "--method", "exchange", "--order"])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and all(w in err for w in words), err
    assert "collision" not in err and "warning" not in err


def test_motion_speeds_in_the_api_are_bounded() -> None:
    from optdesign.motion import Motion

    with pytest.raises(optdesign.InvalidInputError) as e:
        Motion(max_velocity=np.array([1e-300, 1.0]))
    _one_line(e, "max_velocity", "MIN_AXIS_SPEED")


@pytest.mark.parametrize("home", ["abc", {"a": 1}, [None] * 6, np.zeros(6) + 1j])
def test_a_home_pose_that_is_not_real_numbers_is_invalid_input(home) -> None:  # noqa: ANN001
    ur5 = optdesign.load_example("ur5")
    with pytest.raises(optdesign.InvalidInputError) as e:
        optdesign.order_plan(ur5, ur5.random_poses(4, 0), home=home)
    _one_line(e, "home")


def test_complex_poses_are_refused_everywhere_they_enter() -> None:
    ur5 = optdesign.load_example("ur5")
    q = ur5.random_poses(40, 0)
    for call in (lambda: optdesign.order_plan(ur5, q[:5] + 0j),
                 lambda: optdesign.design(ur5, 12, method="exchange", candidates=q + 0j),
                 lambda: optdesign.design(ur5, 4, method="exchange", measured=q[:12] + 1e-3j),
                 lambda: optdesign.evaluate(ur5, q[:12] + 0j),
                 lambda: optdesign.Plan(q[:3] + 0j)):
        with pytest.raises(optdesign.InvalidInputError) as e:
            call()
        _one_line(e, "real numbers", "complex")
