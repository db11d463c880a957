"""The commands and snippets of README.md and docs/tutorial.md work exactly as written.

Each document is replayed in order in a scratch folder (the tutorial's robot file and
hand-made plan are taken from its own code blocks), so a command that reads a file an
earlier command wrote, with the wrong robot, fails here as it would for a reader.
"""

from __future__ import annotations

import shlex
from pathlib import Path

import pytest

from optdesign.cli import main

ROOT = Path(__file__).resolve().parents[2]
TUTORIAL = (ROOT / "docs" / "tutorial.md").read_text()
README = (ROOT / "README.md").read_text()

# Too slow for the suite (minutes, or a UR5 NLP); run by hand.
SLOW = ("optdesign bench", "--example ur5 ", "optdesign simulate")


def blocks(text: str, lang: str) -> list[str]:
    """The fenced code blocks of ``text`` whose fence names ``lang`` ("" for a bare fence)."""
    out, current, in_lang = [], None, None
    for line in text.splitlines(keepends=True):
        if line.startswith("```"):
            if current is None:
                current, in_lang = [], line[3:].strip()
            else:
                if in_lang == lang:
                    out.append("".join(current))
                current = None
        elif current is not None:
            current.append(line)
    return out


def commands(text: str) -> list[str]:
    out = []
    for block in blocks(text, "bash"):
        for line in block.splitlines():
            line = line.split("  #")[0].strip()
            if line.startswith("optdesign ") and not any(s in line + " " for s in SLOW):
                out.append(line)
    return out


def replay(cmds: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    for cmd in cmds:
        code = main(shlex.split(cmd)[1:])
        out, err = capsys.readouterr()
        assert code == 0, f"{cmd}: {err}"
        assert err == "", f"{cmd}: {err}"


@pytest.fixture
def tutorial_dir(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    toml = next(b for b in blocks(TUTORIAL, "toml") if "my-arm.toml" in b)
    (tmp_path / "my-arm.toml").write_text(toml)
    plan = next(b for b in blocks(TUTORIAL, "") if b.startswith("shoulder_deg"))
    (tmp_path / "my-plan.csv").write_text(plan)
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("OPTDESIGN_NO_PROGRESS", "1")
    return tmp_path


def test_tutorial_commands_run_as_written(tutorial_dir: Path, capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip("matplotlib")
    cmds = commands(TUTORIAL)
    assert any(c.startswith("optdesign plot std") for c in cmds) and len(cmds) >= 10
    replay(cmds, capsys)
    for name in ("plan.csv", "plan.yaml", "map.png", "map-joints.svg", "poses.png", "std.png", "plan_deg.csv"):
        assert (tutorial_dir / name).stat().st_size > 0, name


def shown_outputs(text: str) -> list[tuple[str, list[str]]]:
    """``$ optdesign ...`` blocks: the command and the output lines shown (``...`` elides)."""
    out = []
    for block in blocks(text, ""):
        lines = block.rstrip("\n").splitlines()
        if lines and lines[0].startswith("$ optdesign "):
            out.append((lines[0][2:], lines[1:]))
    return out


@pytest.mark.parametrize("doc", ["README", "tutorial"])
def test_shown_output_is_what_the_command_prints(doc: str, tutorial_dir: Path,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    shown = shown_outputs(README if doc == "README" else TUTORIAL)
    assert shown
    for cmd, lines in shown:
        assert main(shlex.split(cmd)[1:]) == 0
        printed = capsys.readouterr().out.splitlines()
        at = 0
        for line in lines:  # each shown line, in order; '...' skips any number of lines
            if line.strip() == "...":
                continue
            assert line in printed[at:], f"{cmd}: {line!r} not printed"
            at = printed.index(line, at) + 1


def test_tutorial_python_api_runs(tutorial_dir: Path, capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip("matplotlib")
    snippets = blocks(TUTORIAL, "python")
    assert len(snippets) == 2
    for code in snippets:
        exec(compile(code, "tutorial.md", "exec"), {})
    out = capsys.readouterr().out
    assert "optimal" in out and "D-efficiency (vs hadamard bound): 1.000000" in out


def test_readme_commands_and_api_run(tutorial_dir: Path, capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip("matplotlib")
    (tutorial_dir / "my-robot.toml").write_text((tutorial_dir / "my-arm.toml").read_text())
    cmds = commands(README)
    assert any(c.startswith("optdesign plot map") for c in cmds)
    replay(cmds, capsys)
    for code in blocks(README, "python"):
        exec(compile(code, "README.md", "exec"), {})


def test_robot_files_page_lists_every_key_and_its_examples_load(tmp_path: Path) -> None:
    """docs/robot-files.md: each table names exactly the keys its parser accepts; every example loads."""
    import re
    import shutil

    import optdesign
    from optdesign import motion, prior
    from optdesign.cell import CONSTRAINT_KEYS
    from optdesign.io import calibration, robot_kinds as rk

    page = (ROOT / "docs" / "robot-files.md").read_text()
    parsers = {"robot.planar": rk.PLANAR_ROBOT_KEYS, "measurement.planar": rk.PLANAR_MEAS_KEYS,
               "robot.dh": rk._DH_KEYS | {"dbeta_joints", "beta_deg", "beta_rad"}, "robot.urdf": rk._URDF_KEYS,
               "measurement": rk._MEAS_KEYS, "parameters": rk._PARAM_KEYS, "prior": set(prior._PRIOR_KEYS),
               "motion": motion._KEYS, "calibration": calibration.CALIBRATION_KEYS, **{("constraints" if k == "constraints" else f"constraints.{k}"): v
                                          for k, v in CONSTRAINT_KEYS.items()}}
    sections = re.split(r"<!-- keys: ([\w.]+) -->", page)  # name, the text up to the next marker, ...
    assert sorted(sections[1::2]) == sorted(parsers)
    for name, body in zip(sections[1::2], sections[2::2]):
        rows = re.findall(r"^\| ((?:`\w+`(?:, )?)+) \|", body.split("\n## ")[0], re.M)  # first cells: keys
        documented = {k for row in rows for k in re.findall(r"`(\w+)`", row)}
        want = set(parsers[name])
        assert documented == want, f"{name}: missing {want - documented}, extra {documented - want}"
    shutil.copy(Path(optdesign.__file__).parent / "data" / "robots" / "ur5.urdf", tmp_path / "ur5.urdf")
    examples = blocks(page, "toml")
    assert len(examples) == 6
    for i, text in enumerate(examples):
        (tmp_path / f"r{i}.toml").write_text(text)
        model = optdesign.load_robot(tmp_path / f"r{i}.toml")
        assert model.name == re.search(r'name = "(.+?)"', text).group(1)
