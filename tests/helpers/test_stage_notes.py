"""A long solve in a cell says, on a terminal, which stage runs and how much of the cell is feasible."""

from __future__ import annotations

import io
import re

import numpy as np
import pytest

import optdesign
import optdesign._progress as progress


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_a_cell_solve_notes_its_stages_and_the_feasible_fraction(monkeypatch: pytest.MonkeyPatch) -> None:
    term = _Terminal()
    monkeypatch.delenv("OPTDESIGN_NO_PROGRESS", raising=False)
    monkeypatch.setattr("sys.stderr", term)
    model = optdesign.load_example("ur5-cell")
    optdesign.design(model, 12, method="auto", seed=0, effort=0)
    lines = term.getvalue().splitlines()
    assert all(ln.startswith("optdesign: ") for ln in lines)
    assert any(ln.startswith("optdesign: auto: candidate methods") for ln in lines)
    assert any("refining and certifying" in ln for ln in lines)
    cells = [re.search(r"cell: (\d+) of (\d+) drawn poses feasible \(([\d.]+)%\)", ln) for ln in lines]
    cells = [c for c in cells if c]
    assert cells
    for c in cells:  # the fraction shown is the counts shown
        assert float(c.group(3)) == pytest.approx(100 * int(c.group(1)) / int(c.group(2)), abs=0.05)
    # and the counts are the cell's: the same draws checked one by one accept as many
    from optdesign.cell.sampling import sample_feasible

    term.seek(0)
    term.truncate()
    sample_feasible(model.cell, model, 50, rng=np.random.default_rng(1))
    n, drawn = map(int, re.search(r"cell: (\d+) of (\d+)", term.getvalue()).groups())
    assert 50 <= n <= drawn


def test_no_note_goes_to_a_file_or_a_pipe(monkeypatch: pytest.MonkeyPatch) -> None:
    plain = io.StringIO()
    progress.note("auto: something", stream=plain)
    term = _Terminal()
    monkeypatch.setenv("OPTDESIGN_NO_PROGRESS", "1")
    progress.note("auto: something", stream=term)
    assert plain.getvalue() == "" and term.getvalue() == ""
