"""The benchmark suite as a user first runs it: ``optdesign bench --quick`` end to end, and a
failing section that never loses the others."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import types
from pathlib import Path

import pytest

import optdesign.bench as bench
from optdesign.bench import ordering

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.timeout(1800)   # about a minute of CPU; on a shared machine that can be ten of wall time
def test_quick_suite_runs_every_section_end_to_end(tmp_path: Path) -> None:
    """The whole quick suite in a fresh process, as ``optdesign bench --quick --out DIR``: exit 0,
    every section's JSON and a report with every section and no failure. Its figures are checked
    where they are facts: the paper's digits, a feasible plan in every cell, no random plan
    a cell cannot execute, ordering never longer than the baseline."""
    out = tmp_path / "bench"
    env = {**os.environ, "OPTDESIGN_CACHE_DIR": str(tmp_path / "cache"), "OPTDESIGN_NO_PROGRESS": "1"}
    proc = subprocess.run([sys.executable, "-m", "optdesign", "bench", "--quick", "--out", str(out)],
                          capture_output=True, text=True, env=env, timeout=1700, check=False)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "Traceback" not in proc.stderr and "error:" not in proc.stderr
    report = (out / "REPORT.md").read_text()
    assert "Failed sections" not in report and "report writer of this section failed" not in report
    for name in bench.SECTIONS:
        data = json.loads((out / "results" / f"{name}.json").read_text())
        # a section a quick run skips whole says why and has no rows (cells_real: minutes per arm)
        skipped = bool(data.get("skipped")) and not data.get("rows")
        assert data["quick"] is True and data["elapsed_s"] > 0 and (skipped or data["cpu_s"] > 0), name
        assert f"## {bench._module(name).TITLE}" in report
    t1 = json.loads((out / "results" / "table1.json").read_text())
    assert [round(x, 2) for x in t1["columns"]["proposed"]["dq_mdeg"]] == t1["paper"]["proposed"]["dq_mdeg"]
    cells = json.loads((out / "results" / "cells.json").read_text())
    assert cells["cases"] and all(r["feasible_fraction"] == 1.0 for c in cells["cases"] for r in c["rows"])
    timed = json.loads((out / "results" / "speed.json").read_text())["cells"]
    assert timed["designs"] and all(d[k]["feasible"] and d[k]["box_d_eff"] <= 1.0 + 1e-9
                                    for d in timed["designs"] for k in ("first", "later"))
    rows = json.loads((out / "results" / "ordering.json").read_text())["rows"]
    in_cells = [r for r in rows if r["cell"]]
    assert in_cells and all(r["plan"] == "random feasible" and r["status"] != "infeasible" for r in in_cells)
    assert all(r["ordered_s"] <= r["nn2opt_s"] + 1e-9 for r in rows)
    assert all(r["ordered_s"] <= r["designed_s"] + 1e-9 for r in rows if r["designed_s"] is not None)


def _fake_section(name: str, run, markdown=None) -> types.SimpleNamespace:  # noqa: ANN001
    return types.SimpleNamespace(NAME=name, TITLE=f"title of {name}", run=run,
                                 markdown=markdown or (lambda d, b: f"value {d['value']}"))


def test_a_failing_section_never_loses_the_others(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    def boom(ctx):  # noqa: ANN001, ANN202
        raise RuntimeError("no plan\nsecond line")

    def bad_writer(d, b):  # noqa: ANN001, ANN202
        return d["missing"]

    fakes = {"table1": _fake_section("table1", lambda ctx: {"value": 1}),
             "fig1": _fake_section("fig1", boom),
             "ladder": _fake_section("ladder", lambda ctx: {"value": 3}, bad_writer),
             "scaling": _fake_section("scaling", lambda ctx: {"value": 4})}
    monkeypatch.setattr(bench, "_module", lambda name: fakes[name])
    monkeypatch.setattr(bench, "measure_baseline", lambda: 1e-5)
    monkeypatch.setattr(bench, "_summary", lambda loaded: [])
    code = bench.main(["--only", "table1", "--only", "fig1", "--only", "ladder", "--only", "scaling",
                       "--out", str(tmp_path)])
    err = capsys.readouterr().err
    assert code == 1
    errors = [ln for ln in err.splitlines() if ln.startswith("error:")]
    assert errors == ["error: benchmark section fig1 failed: RuntimeError: no plan",
                      "error: benchmark section ladder failed: report writer: KeyError: 'missing'"]
    # Each section that ran is written, the failed one is not, and the report has all of them.
    assert sorted(p.stem for p in (tmp_path / "results").glob("*.json")) == ["ladder", "scaling", "table1"]
    report = (tmp_path / "REPORT.md").read_text()
    assert "value 1" in report and "value 4" in report and "## title of ladder" in report
    assert "- `fig1`: RuntimeError: no plan" in report and "second line" not in report


def test_ordering_report_writes_an_infeasible_row() -> None:
    """The row that crashed the report: a random plan in a cell with no safe run."""
    row = {"robot": "ur5-cell", "m": 12, "plan": "random", "status": "infeasible", "designed_s": None,
           "ordered_s": None, "nn2opt_s": None, "measure_s": 24.0, "order_time_s": 0.5, "nn2opt_time_s": 0.4,
           "via_moves": 0}
    ok = {**row, "robot": "ur5", "status": "optimal", "designed_s": 40.0, "ordered_s": 36.0, "nn2opt_s": 36.0,
          "lkh_gap": 0.0}
    text = ordering.markdown({"skipped": [], "rows": [row, ok]}, 1e-3)
    cells = {ln.split("|")[1].strip(): [c.strip() for c in ln.strip("|").split("|")]
             for ln in text.splitlines() if ln.startswith("| ur5")}
    assert cells["ur5-cell"][3:7] == ["infeasible", "n/a", "n/a", "n/a"]
    assert cells["ur5-cell"][8:10] == ["n/a", "n/a"]
    assert cells["ur5"][8] == "10.0" and cells["ur5"][9] == "25.0"   # 1 - 36/40; moving 1 - 12/16


def test_random_plans_in_a_cell_are_feasible() -> None:
    import optdesign

    model = optdesign.load_example("ur5-cell")
    q, source = ordering._plan(model, 12, quick=True, seed=0)
    assert source == "random feasible" and q.shape == (12, 6)
    assert model.cell.feasible(model, q).all()
    free = optdesign.load_example("ur5")
    q_free, source = ordering._plan(free, 12, quick=True, seed=0)
    assert source == "random" and not model.cell.feasible(model, q_free).all()  # what a plain draw gives
