"""select / select_continuous on numbers that used to give silently wrong answers, and max_time.

Complex blocks or Jacobians were cut to their real part with only a warning; a slow
``jac_fn`` had no time limit. The clock is a fake one advanced by each ``jac_fn`` call, so the
time tests assert call counts, not wall-clock times.
"""

from __future__ import annotations

import types

import numpy as np
import pytest

import optdesign._select as select_module
from optdesign import select, select_continuous
from optdesign.errors import InvalidInputError


def _jac(q: np.ndarray) -> np.ndarray:
    q = np.atleast_2d(q)
    return np.stack([np.cos(q[:, 0]), np.sin(q[:, 1]), np.ones(len(q))], axis=-1)[:, None, :]


def _one_line(fn, *args, **kwargs) -> str:  # noqa: ANN001
    with pytest.raises(InvalidInputError) as e:
        fn(*args, **kwargs)
    assert "\n" not in str(e.value)
    return str(e.value)


def test_select_rejects_complex_blocks() -> None:
    B = np.random.default_rng(0).standard_normal((30, 1, 3))
    assert select(B, 4, seed=0).indices.size == 4
    assert "complex" in _one_line(select, B + 1e-3j * B, 4)


def test_select_continuous_rejects_a_complex_jac_fn() -> None:
    msg = _one_line(select_continuous, lambda q: _jac(q) * (1 + 1e-9j), [-1, -1], [1, 1], 4)
    assert "jac_fn" in msg and "complex" in msg


def test_select_continuous_jac_fn_overflowing_late() -> None:
    calls = [0]

    def jac(q: np.ndarray) -> np.ndarray:
        calls[0] += 1
        return _jac(q) * (1e200 if calls[0] > 4 else 1.0)

    msg = _one_line(select_continuous, jac, [-1, -1], [1, 1], 4, seed=0)
    assert "jac_fn" in msg and "overflow" in msg


@pytest.fixture
def fake_clock(monkeypatch):  # noqa: ANN201
    """A clock that a jac_fn call advances by one second; returns (clock, jac_fn, calls)."""
    clock, calls = [0.0], [0]

    def jac(q: np.ndarray) -> np.ndarray:
        # A call that starts after the deadline would be a second too many.
        calls.append(clock[0])
        calls[0] += 1
        clock[0] += 1.0
        return _jac(q)

    monkeypatch.setattr(select_module, "time", types.SimpleNamespace(perf_counter=lambda: clock[0]))
    return clock, jac, calls


@pytest.mark.parametrize("max_time", [4.0, 9.0])
def test_max_time_stops_between_jac_fn_calls(fake_clock, max_time: float) -> None:
    clock, jac, calls = fake_clock
    res = select_continuous(jac, [-1, -1], [1, 1], 4, seed=0, max_time=max_time)
    starts = calls[1:]
    assert max(starts) <= max_time and calls[0] == int(max_time) + 1  # none began after the deadline
    assert res.status == "user_limit" and "max_time" in res.message
    # The design is over the candidates; its value is that of its poses' blocks.
    assert res.poses.shape == (4, 2)
    assert all(any(np.allclose(p, c) for c in res.candidates) for p in res.poses)
    B = _jac(res.poses)[:, 0, :]
    assert res.value == pytest.approx(np.linalg.slogdet(B.T @ B)[1], rel=1e-9)


def test_max_time_before_the_candidates_is_one_line(fake_clock) -> None:
    _, jac, _ = fake_clock
    msg = _one_line(select_continuous, jac, [-1, -1], [1, 1], 4, seed=0, max_time=1.0)
    assert "max_time" in msg and "n_candidates" in msg


def test_max_time_long_enough_changes_nothing(fake_clock) -> None:
    _, jac, _ = fake_clock
    a = select_continuous(jac, [-1, -1], [1, 1], 4, seed=0, max_time=1e9)
    b = select_continuous(_jac, [-1, -1], [1, 1], 4, seed=0)
    assert a.status == b.status != "user_limit" and a.value == pytest.approx(b.value, rel=1e-12)


@pytest.mark.parametrize("bad", [0, -1.0, float("nan"), "soon"])
def test_max_time_must_be_positive_seconds(bad) -> None:  # noqa: ANN001
    assert "max_time" in _one_line(select_continuous, _jac, [-1, -1], [1, 1], 4, max_time=bad)


def test_select_continuous_candidate_count_is_bounded(monkeypatch) -> None:
    from optdesign import limits

    monkeypatch.setattr(limits, "MAX_CANDIDATES", 100)
    msg = _one_line(select_continuous, _jac, [-1, -1], [1, 1], 4, n_candidates=101)
    assert "MAX_CANDIDATES" in msg and "101" in msg
