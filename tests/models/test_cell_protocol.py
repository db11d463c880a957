"""The measuring-cell protocol a model declares (``KinematicModel.cell``)."""

from __future__ import annotations

import numpy as np
import pytest

import optdesign
from optdesign.errors import InvalidInputError
from optdesign.models import CheckedCell, MeasuringCell


class OnlyFeasible:
    def feasible(self, model, q):  # noqa: ANN001, ANN201
        return np.atleast_2d(q)[:, 0] > 0


def test_a_cell_is_what_offers_feasible_and_the_shipped_ones_say_why() -> None:
    model = optdesign.load_example("paper-2dof")
    assert model.cell is None
    user = model.with_setup(cell=OnlyFeasible())
    assert isinstance(user.cell, MeasuringCell) and not isinstance(user.cell, CheckedCell)
    shipped = optdesign.load_example("ur5-cell").cell
    assert isinstance(shipped, CheckedCell)
    # evaluate reports the exact check only for a cell that says why a pose is refused
    q = np.array([[0.5, 0.1], [-0.5, 0.2], [1.0, 1.0]])
    assert optdesign.evaluate(user, q, check_limits=False).cell is None
    assert user.with_setup(cell=None).cell is None


@pytest.mark.parametrize("bad", [object(), "half", 3])
def test_an_object_without_feasible_is_refused_in_one_line(bad: object) -> None:
    model = optdesign.load_example("paper-2dof")
    with pytest.raises(InvalidInputError, match="feasible") as e:
        model.with_setup(cell=bad)
    assert "\n" not in str(e.value)
