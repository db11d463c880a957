"""Where the benchmark suite writes, its timing baseline, and its call of ``select``."""

from __future__ import annotations

import itertools
import re
from pathlib import Path

import numpy as np
import pytest

import optdesign.bench as bench
from optdesign.bench.common import logdet_of, measure_baseline, times_baseline, try_select
from optdesign.cli import main as cli_main
from optdesign.errors import InvalidInputError

CHECKOUT_BENCHMARKS = Path(__file__).resolve().parents[2] / "benchmarks"


def test_default_out_dir_is_a_new_timestamped_folder(tmp_path):
    first = bench.default_out_dir(now=0.0, base=tmp_path)
    assert first.parent == tmp_path and re.fullmatch(r"optdesign-bench-\d{8}-\d{6}", first.name)
    first.mkdir()
    second = bench.default_out_dir(now=0.0, base=tmp_path)  # same second: never the same folder
    assert second == tmp_path / f"{first.name}-2" and not second.exists()


def test_a_file_as_out_is_a_one_line_error(tmp_path):
    f = tmp_path / "report.md"
    f.write_text("keep me")
    for bad in (f, f / "sub"):
        with pytest.raises(InvalidInputError) as info:
            bench.resolve_out_dir(bad)
        assert "is a file" in str(info.value) and "\n" not in str(info.value)
    assert bench.resolve_out_dir(tmp_path / "new") == tmp_path / "new"


def test_cli_bench_out_file_exits_2_in_one_line_and_keeps_the_file(tmp_path, capsys):
    f = tmp_path / "out.json"
    f.write_text("old")
    assert cli_main(["bench", "--quick", "--only", "table1", "--out", str(f)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "is a file" in err and "Traceback" not in err
    assert f.read_text() == "old"


def _record_run_suite(monkeypatch):
    seen = {}

    def fake(quick=False, only=None, out_dir=None, seed=0, verbose=True):
        seen["out_dir"] = Path(out_dir)
        return {}

    monkeypatch.setattr(bench, "run_suite", fake)
    return seen


def test_cli_bench_default_writes_a_new_folder_in_the_current_directory(tmp_path, monkeypatch, capsys):
    seen = _record_run_suite(monkeypatch)
    monkeypatch.chdir(tmp_path)
    assert cli_main(["bench", "--quick"]) == 0
    out = seen["out_dir"]
    assert out.parent == tmp_path and out.name.startswith("optdesign-bench-")
    assert out.resolve() != CHECKOUT_BENCHMARKS.resolve()


def test_the_checkout_script_never_writes_over_the_committed_report_by_default(tmp_path, monkeypatch, capsys):
    """``python benchmarks/run.py`` has the defaults of ``optdesign bench``: a new folder in the
    current directory; the committed folder only when ``--out`` names it."""
    seen = _record_run_suite(monkeypatch)
    monkeypatch.chdir(tmp_path)
    assert bench.main(["--quick"]) == 0
    assert seen["out_dir"].parent == tmp_path and seen["out_dir"].name.startswith("optdesign-bench-")
    assert bench.main(["--quick", "--out", str(tmp_path / "benchmarks")]) == 0
    assert seen["out_dir"] == tmp_path / "benchmarks"
    run_py = (CHECKOUT_BENCHMARKS / "run.py").read_text()
    assert "raise SystemExit(main())" in run_py and "default_out" not in run_py


def _fake_clock(durations):
    """A timer whose consecutive (start, stop) pairs are ``durations`` apart."""
    ticks = itertools.accumulate(itertools.chain.from_iterable((0.0, d) for d in durations))
    return lambda: next(ticks)


def test_baseline_ignores_a_loaded_stretch_that_breaks_a_single_median():
    # 300 calls of 10 us, of which the middle 180 ran while another process held the core (20 ms):
    # the median of all calls is 20 ms (the failure of the old baseline), the quiet cost is 10 us.
    durations = [1e-5] * 60 + [2e-2] * 180 + [1e-5] * 60
    assert np.median(durations) == 2e-2
    got = measure_baseline(repeats=300, blocks=5, timer=_fake_clock(durations), call=lambda: None)
    assert got == pytest.approx(1e-5)
    # Without load, the same figure as a plain median.
    steady = list(np.random.default_rng(0).permutation(np.linspace(0.9e-5, 1.1e-5, 300)))
    got = measure_baseline(repeats=300, blocks=5, timer=_fake_clock(steady), call=lambda: None)
    assert got == pytest.approx(np.median(steady), rel=0.05)


@pytest.mark.parametrize("ratio", [1e-4, 0.0123, 0.469, 0.999, 1.0, 4.21, 9.99, 10.04, 57.3, 99.6, 870.4, 1.2e6])
def test_times_baseline_keeps_enough_digits_never_zero(ratio):
    text = times_baseline(ratio * 2e-2, 2e-2)
    assert float(text) > 0 and float(text) == pytest.approx(ratio, rel=0.06)


def test_times_baseline_without_a_baseline():
    assert times_baseline(1.0, float("nan")) == "n/a" and times_baseline(1.0, 0.0) == "n/a"
    # The reported failure: 9.38 ms against a (broken) 20 ms baseline printed "0".
    assert times_baseline(9.38e-3, 2e-2) == "0.47"


def test_try_select_reads_select_documented_fields_against_brute_force():
    rng = np.random.default_rng(3)
    blocks = rng.normal(size=(9, 2, 3))
    k = 3
    best = max(logdet_of(blocks, c) for c in itertools.combinations(range(9), k))
    got = try_select(blocks, k)
    assert got["status"] == "ok" and got["n"] == k
    assert got["log_det"] <= best + 1e-9
    assert got["bound"] >= best - 1e-9  # a certified bound is never below the true optimum
    assert try_select(blocks, 0)["status"] == "error"


def test_try_select_is_seeded_so_a_row_is_the_same_in_every_run():
    import optdesign

    blocks = np.random.default_rng(4).normal(size=(200, 2, 6))
    a, b = try_select(blocks, 8, seed=7), try_select(blocks, 8, seed=7)
    assert a["log_det"] == b["log_det"] and a["bound"] == b["bound"]
    ref = optdesign.select(blocks, 8, criterion="D", seed=7)
    assert a["log_det"] == logdet_of(blocks, np.asarray(ref.indices))


def test_cells_real_section_skips_a_quick_run_and_tables_its_rows():
    """The real-URDF section is one of the suite's; a quick run has no row but says why; a full
    run's rows (arm, poses, status, D-eff, s, x baseline, violating poses) reach the table."""
    from types import SimpleNamespace

    from optdesign.bench import cells_real

    assert "cells_real" in bench.SECTIONS and bench._module("cells_real").NAME == "cells_real"
    quick = cells_real.run(SimpleNamespace(quick=True, log=lambda msg: None))
    assert quick["rows"] == [] and "quick run" in cells_real.markdown(quick, 1e-3)
    row = {"arm": "ur10", "m": 20, "status": "converged", "d_eff": 0.95296, "seconds": 65.48,
           "x_baseline": 121790.0, "violating": 0}
    table = cells_real.markdown({"rows": [row], "skipped": []}, 1e-3)
    assert "| ur10 | 20 | converged | 0.9530 | 65.48 | 121790 | 0 |" in table
