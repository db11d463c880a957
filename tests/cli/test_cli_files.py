"""Output files: an unwritable place is one line and exit 2; several outputs are written all or none."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

import optdesign
from optdesign.cli import main

# Places no file can be created in, even by root (permission bits do not tell).
UNWRITABLE = ["/proc/optdesign-x.csv", "/sys/optdesign-x.csv"]


def _unwritable(tmp_path: Path) -> list[str]:
    (tmp_path / "a-file").write_text("x")
    places = [p for p in UNWRITABLE if Path(p).parent.is_dir()]
    return [*places, str(tmp_path / "a-file" / "x.csv")]


@pytest.fixture
def plan12(tmp_path: Path) -> Path:
    ur5 = optdesign.load_example("ur5")
    p = tmp_path / "p.csv"
    optdesign.Plan(ur5.random_poses(8, np.random.default_rng(0)), ur5.joint_names, robot="ur5").to_csv(p)
    return p


def _one_line_exit_2(argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    code = main(argv)
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "cannot write" in err and "Traceback" not in err, err
    return err


@pytest.mark.parametrize("which", range(3))
def test_an_unwritable_place_is_one_line_exit_2_for_every_writer(tmp_path: Path, plan12: Path, which: int,
                                                                 capsys: pytest.CaptureFixture[str]) -> None:
    places = _unwritable(tmp_path)
    if which >= len(places):
        pytest.skip("no /proc or /sys here")
    bad = places[which]
    png = str(Path(bad).with_suffix(".png"))
    for argv in (["solve", "--example", "paper-6dof", "--out", bad],
                 ["order", str(plan12), "--example", "ur5", "--out", bad],
                 ["order", str(plan12), "--example", "ur5", "--route", bad],
                 ["export", "paper-6dof-eq10", "--to", bad, "--example", "paper-6dof"]):
        _one_line_exit_2(argv, capsys)
    pytest.importorskip("matplotlib")
    _one_line_exit_2(["order", str(plan12), "--example", "ur5", "--plot", png], capsys)
    _one_line_exit_2(["plot", "std", "--example", "paper-6dof", "--plan", "paper-6dof-eq10", "--out", png],
                     capsys)


def test_the_api_refuses_an_unwritable_place_in_one_line(tmp_path: Path) -> None:
    plan = optdesign.load_plan("paper-6dof-eq10")
    for bad in _unwritable(tmp_path):
        with pytest.raises(optdesign.InvalidInputError, match="cannot write") as e:
            plan.to_csv(bad)
        assert "\n" not in str(e.value)


def _fail_on(monkeypatch: pytest.MonkeyPatch, name: str) -> None:
    """Make the replacement of the target called ``name`` fail, as a full disk or a vanished
    folder would after the checks passed."""
    real = os.replace

    def replace(src, dst):  # noqa: ANN001, ANN202
        if Path(dst).name == name:
            raise OSError(28, "No space left on device")
        return real(src, dst)

    monkeypatch.setattr(os, "replace", replace)


@pytest.mark.parametrize("argv, second", [
    (["order", "{plan}", "--example", "ur5", "--out", "o.csv", "--route", "r.csv"], "r.csv"),
    (["solve", "--example", "ur5", "--poses", "12", "--method", "exchange", "--order", "--out", "o.csv",
      "--route", "r.csv"], "r.csv"),
])
def test_when_the_second_file_fails_the_first_is_left_as_it_was(
        tmp_path: Path, plan12: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str],
        argv: list[str], second: str) -> None:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "o.csv").write_text("old plan\n")
    _fail_on(monkeypatch, second)
    err = _one_line_exit_2([a.replace("{plan}", str(plan12)) for a in argv], capsys)
    assert "r.csv" in err and "No space left" in err
    assert (tmp_path / "o.csv").read_text() == "old plan\n" and not (tmp_path / "r.csv").exists()
    assert sorted(os.listdir(tmp_path)) == ["a-file", "o.csv", "p.csv"] or \
        sorted(os.listdir(tmp_path)) == ["o.csv", "p.csv"]


def test_a_picture_that_fails_to_render_leaves_the_ordered_plan_as_it_was(
        tmp_path: Path, plan12: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip("matplotlib")
    import optdesign.plot as plot

    monkeypatch.chdir(tmp_path)
    (tmp_path / "o.csv").write_text("old plan\n")

    def broken(fig, path):  # noqa: ANN001, ANN202
        def write(tmp):  # noqa: ANN001, ANN202
            Path(tmp).write_text("half a picture")
            raise OSError(28, "No space left on device")
        return write

    monkeypatch.setattr(plot, "picture_writer", broken)
    _one_line_exit_2(["order", str(plan12), "--example", "ur5", "--out", "o.csv", "--plot", "run.png"], capsys)
    assert (tmp_path / "o.csv").read_text() == "old plan\n"
    assert sorted(os.listdir(tmp_path)) == ["o.csv", "p.csv"]


def test_all_outputs_are_written_when_nothing_fails(tmp_path: Path, plan12: Path,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    o, r = tmp_path / "o.csv", tmp_path / "r.csv"
    o.write_text("old plan\n")
    assert main(["order", str(plan12), "--example", "ur5", "--out", str(o), "--route", str(r)]) == 0
    given = optdesign.load_plan(plan12).q
    ordered = optdesign.load_plan(o).q
    assert sorted(map(tuple, np.round(ordered, 9))) == sorted(map(tuple, np.round(given, 9)))
    assert r.read_text().startswith("step,kind,pose,arrival_s")


def test_warnings_are_in_the_json_as_well_as_on_stderr(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import json

    text = (Path(optdesign.__file__).parent / "data" / "robots" / "ur5.toml").read_text()
    lines = [ln for ln in text.splitlines() if not ln.startswith("markers_m")]  # the marker at the flange:
    (tmp_path / "r.toml").write_text("\n".join(lines) + "\n")                  # on the last joint's axis
    assert main(["solve", str(tmp_path / "r.toml"), "--poses", "12", "--method", "exchange", "--json"]) == 0
    out, err = capsys.readouterr()
    d = json.loads(out)
    shown = [ln for ln in err.splitlines() if ": warning: " in ln]
    assert len(shown) == 1 and "on the axis of the last joint" in shown[0]
    assert d["warnings"] == [shown[0].split(": warning: ", 1)[1]]
    assert main(["solve", "--example", "ur5", "--poses", "12", "--method", "exchange", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["warnings"] == []  # none left from the run before
