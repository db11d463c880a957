"""Every command and snippet of README.md and docs/ works exactly as written.

Each document is replayed in order in a scratch folder, so a command that reads a file an
earlier command wrote, with the wrong robot, fails here as it would for a reader. Commands
come from ``bash``/``sh`` blocks (``optdesign ...`` lines) and from ``console`` and bare
blocks (``$ optdesign ...`` lines, with the output shown below them). Every shown output line
must be printed, in order (``...`` elides); where the figures depend on a plan a solver finds
rather than on the seeded inputs (:data:`ILLUSTRATIVE`), the line is compared with its numbers
masked. Files a document only names (``done.csv``, ``safe.csv``, ``task.csv``) are made here
for the robot its commands use; the robot file and hand-made plan of a document
are taken from its own code blocks. One disk cache serves the whole module (the bounds of a
robot are computed once), as a user's cache serves their later runs.
"""

from __future__ import annotations

import re
import shlex
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest

import optdesign
from optdesign.cli import main

ROOT = Path(__file__).resolve().parents[2]
DOCS = ("README.md", "docs/tutorial.md", "docs/ordering.md", "docs/sequential.md")
TEXT = {doc: (ROOT / doc).read_text() for doc in DOCS}
TUTORIAL = TEXT["docs/tutorial.md"]

#: Commands run elsewhere in the suite, exactly as written plus an output folder: the quick
#: benchmark suite takes about a minute and has its own end-to-end test.
ELSEWHERE = {"optdesign bench --quick": "tests/bench/test_bench_quick_suite.py"}
#: Shown outputs whose figures are illustrative: the run times of a plan that ``auto`` designs
#: (they change with the plan found); the lines are compared with their numbers masked.
ILLUSTRATIVE = ("optdesign order u12.csv --example ur5",)


@dataclass
class Example:
    """One command of a document, with the output lines it shows (empty when none)."""

    cmd: str
    shown: list[str] = field(default_factory=list)


def blocks(text: str) -> list[tuple[str, str]]:
    """The fenced code blocks of ``text``: (language, body) in order ("" for a bare fence)."""
    out, current, lang = [], None, ""
    for line in text.splitlines(keepends=True):
        if line.startswith("```"):
            if current is None:
                current, lang = [], line[3:].strip()
            else:
                out.append((lang, "".join(current)))
                current = None
        elif current is not None:
            current.append(line)
    return out


def _strip(line: str) -> str:
    return line.split("  #")[0].strip()


def examples(text: str) -> list[Example]:
    """Every ``optdesign`` command of a document, in order, with the output shown after it."""
    out: list[Example] = []
    for lang, body in blocks(text):
        if lang not in ("bash", "sh", "console", ""):
            continue
        for line in body.rstrip("\n").splitlines():
            if line.startswith("$ "):
                cmd = _strip(line[2:])
                out.append(Example(cmd)) if cmd.startswith("optdesign ") else out.append(Example(""))
            elif lang in ("bash", "sh") and _strip(line).startswith("optdesign "):
                out.append(Example(_strip(line)))
            elif out and lang in ("console", "") and out[-1].cmd and body.lstrip().startswith("$ "):
                out[-1].shown.append(line)
    return [e for e in out if e.cmd]


def _mask(line: str) -> str:
    return re.sub(r"\d+(\.\d+)?", "#", line)


@pytest.fixture(scope="module")
def shared_cache(tmp_path_factory: pytest.TempPathFactory):  # noqa: ANN201
    """One disk cache for the module; the background work its commands start (kernel builds,
    tight bounds) is stopped at the end, not left computing into a folder nobody reads."""
    from optdesign.bench import stop_background_work

    yield tmp_path_factory.mktemp("docs-cache")
    stop_background_work()


def _plan_file(model: optdesign.KinematicModel, q: np.ndarray, path: Path) -> None:
    optdesign.Plan(q, model.joint_names, robot=model.name).to_csv(path)


@pytest.fixture
def scratch(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, shared_cache: Path):  # noqa: ANN201
    """A folder with the files the documents name, the shared cache and no progress lines."""
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("OPTDESIGN_NO_PROGRESS", "1")
    monkeypatch.setenv("OPTDESIGN_CACHE_DIR", str(shared_cache))

    def prepare(doc: str) -> Path:
        text = TEXT[doc] if any("my-arm.toml" in b for lang, b in blocks(TEXT[doc]) if lang == "toml") else TUTORIAL
        toml = next(b for lang, b in blocks(text) if lang == "toml" and "my-arm.toml" in b)
        (tmp_path / "my-arm.toml").write_text(toml)
        (tmp_path / "my-robot.toml").write_text(toml)
        own = [b for lang, b in blocks(TEXT[doc]) if lang == "" and b.startswith("shoulder_deg")]
        plan = own[0] if own else next(b for lang, b in blocks(TUTORIAL) if lang == "" and b.startswith("shoulder_deg"))
        (tmp_path / "my-plan.csv").write_text(plan)
        irb = optdesign.load_example("irb120")
        _plan_file(irb, irb.random_poses(10, np.random.default_rng(0)), tmp_path / "done.csv")
        arm = optdesign.load_robot(tmp_path / "my-arm.toml")
        _plan_file(arm, arm.random_poses(50, np.random.default_rng(1)), tmp_path / "task.csv")
        cell = optdesign.load_example("ur5-cell")
        _plan_file(cell, cell.cell.sample_feasible(cell, 300, np.random.default_rng(2)), tmp_path / "safe.csv")
        return tmp_path

    return prepare


def replay(doc: str, capsys: pytest.CaptureFixture[str]) -> list[Example]:
    """Run every command of ``doc`` in order; each must exit 0, print nothing on stderr and
    print the output it shows."""
    ran = []
    for ex in examples(TEXT[doc]):
        if ex.cmd in ELSEWHERE:
            continue
        code = main(shlex.split(ex.cmd)[1:])
        out, err = capsys.readouterr()
        assert code == 0, f"{doc}: {ex.cmd}: {err}"
        assert err == "", f"{doc}: {ex.cmd}: {err}"
        printed = out.splitlines()
        masked = any(ex.cmd.startswith(c) for c in ILLUSTRATIVE)
        if masked:
            printed = [_mask(p) for p in printed]
        at = 0
        for line in ex.shown:  # each shown line, in order; '...' skips any number of lines
            if line.strip() == "...":
                continue
            want = _mask(line) if masked else line
            assert want in printed[at:], f"{doc}: {ex.cmd}: {line!r} not printed"
            at = printed.index(want, at) + 1
        ran.append(ex)
    return ran


def test_every_document_with_commands_is_replayed() -> None:
    """A new page of docs/ with commands must be added to DOCS; the parser finds the examples."""
    pages = {f"docs/{p.name}" for p in (ROOT / "docs").glob("*.md")}
    with_commands = {p for p in pages if examples((ROOT / p).read_text())}
    assert with_commands <= set(DOCS), sorted(with_commands - set(DOCS))
    readme = examples(TEXT["README.md"])
    order = next(e for e in readme if e.cmd.startswith("optdesign order u12.csv"))
    assert order.shown[0] == "status: optimal (held-karp)" and len(order.shown) == 3
    assert [e.cmd for e in readme if e.cmd.startswith("optdesign solve --example ur5-cell")] == [
        "optdesign solve --example ur5-cell --poses 20 --out plan.csv",
        "optdesign solve --example ur5-cell --poses 20 --candidates safe.csv"]
    for cmd, where in ELSEWHERE.items():
        assert any(e.cmd == cmd for e in readme)
        assert f'"{cmd.split()[1]}", "{cmd.split()[2]}"' in (ROOT / where).read_text()


@pytest.mark.parametrize("doc", DOCS)
def test_commands_run_as_written_and_print_what_they_show(doc: str, scratch, capsys) -> None:  # noqa: ANN001
    pytest.importorskip("matplotlib")
    folder = scratch(doc)
    ran = replay(doc, capsys)
    assert ran, doc
    for ex in ran:  # every file a command says it writes is there
        args = shlex.split(ex.cmd)
        for flag in ("--out", "--plot", "--route"):
            if flag in args and args[args.index(flag) + 1] != "-":
                assert (folder / args[args.index(flag) + 1]).stat().st_size > 0, ex.cmd


def test_python_snippets_run(scratch, capsys) -> None:  # noqa: ANN001
    pytest.importorskip("matplotlib")
    scratch("docs/tutorial.md")
    snippets = [(doc, b) for doc in DOCS for lang, b in blocks(TEXT[doc]) if lang == "python"]
    assert len(snippets) >= 6
    for doc, code in snippets:
        exec(compile(code, doc, "exec"), {})
    out = capsys.readouterr().out
    assert "optimal" in out and "D-efficiency (vs hadamard bound): 1.000000" in out


def test_robot_files_page_lists_every_key_and_its_examples_load(tmp_path: Path) -> None:
    """docs/robot-files.md: each table names exactly the keys its parser accepts; every example loads."""
    import shutil

    from optdesign import motion, prior
    from optdesign.cell import CONSTRAINT_KEYS
    from optdesign.io import calibration, controller, robot_kinds as rk

    page = (ROOT / "docs" / "robot-files.md").read_text()
    parsers = {"robot.planar": rk.PLANAR_ROBOT_KEYS, "measurement.planar": rk.PLANAR_MEAS_KEYS,
               "robot.dh": rk._DH_KEYS | {"dbeta_joints", "beta_deg", "beta_rad"}, "robot.urdf": rk._URDF_KEYS,
               "measurement": rk._MEAS_KEYS, "parameters": rk._PARAM_KEYS, "prior": set(prior._PRIOR_KEYS),
               "motion": motion._KEYS, "calibration": calibration.CALIBRATION_KEYS, "controller": controller._KEYS,
               **{("constraints" if k == "constraints" else f"constraints.{k}"): v
                  for k, v in CONSTRAINT_KEYS.items()}}
    sections = re.split(r"<!-- keys: ([\w.]+) -->", page)  # name, the text up to the next marker, ...
    assert sorted(sections[1::2]) == sorted(parsers)
    for name, body in zip(sections[1::2], sections[2::2]):
        rows = re.findall(r"^\| ((?:`\w+`(?:, )?)+) \|", body.split("\n## ")[0], re.M)  # first cells: keys
        documented = {k for row in rows for k in re.findall(r"`(\w+)`", row)}
        want = set(parsers[name])
        assert documented == want, f"{name}: missing {want - documented}, extra {documented - want}"
    shutil.copy(Path(optdesign.__file__).parent / "data" / "robots" / "ur5.urdf", tmp_path / "ur5.urdf")
    examples = [body for lang, body in blocks(page) if lang == "toml"]
    assert len(examples) == 6
    for i, text in enumerate(examples):
        (tmp_path / f"r{i}.toml").write_text(text)
        model = optdesign.load_robot(tmp_path / f"r{i}.toml")
        assert model.name == re.search(r'name = "(.+?)"', text).group(1)
