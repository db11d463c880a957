"""The experiment scripts of benchmarks/experiments/ share one harness and never overwrite results by surprise."""

from __future__ import annotations

import ast
import importlib.util
import json
import sys
from argparse import Namespace
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
EXPERIMENTS = ROOT / "benchmarks" / "experiments"
SCRIPTS = sorted(EXPERIMENTS.glob("bench_*.py"))


@pytest.fixture(scope="module")
def harness():
    spec = importlib.util.spec_from_file_location("_experiments_harness", EXPERIMENTS / "_harness.py")
    mod = importlib.util.module_from_spec(spec)
    path = list(sys.path)
    try:
        spec.loader.exec_module(mod)
    finally:
        sys.path[:] = path  # the harness puts the checkout first; the suite keeps its own path
    return mod


def test_the_seven_scripts_moved_and_nothing_is_left_behind():
    assert [p.name for p in SCRIPTS] == ["bench_identify.py", "bench_import.py", "bench_nlp.py", "bench_parallel_seeds.py",
                                         "bench_patterns.py", "bench_select.py", "bench_spatial_design.py",
                                         "bench_spatial_jacobian.py"]
    assert not list((ROOT / "benchmarks").glob("bench_*.py"))
    assert not (ROOT / "optdesign" / "patterns" / "spatial.py").exists()
    assert not (ROOT / "benchmarks" / "results" / "spatial_design_main_84b2bcf.json").exists()


@pytest.mark.parametrize("script", SCRIPTS, ids=lambda p: p.name)
def test_each_script_imports_the_harness_first_and_writes_only_through_it(script):
    tree = ast.parse(script.read_text())
    body = [n for n in tree.body if not (isinstance(n, ast.Expr) and isinstance(n.value, ast.Constant))
            and not (isinstance(n, ast.ImportFrom) and n.module == "__future__")]
    first = body[0]
    # Before numpy loads: the BLAS thread count is read once, when the library starts.
    assert isinstance(first, ast.Import) and first.names[0].name == "_harness", ast.dump(first)
    calls = {n.func.attr for n in ast.walk(tree) if isinstance(n, ast.Call) and isinstance(n.func, ast.Attribute)}
    assert not calls & {"write_text", "write_bytes"}, calls
    opens = [n for n in ast.walk(tree) if isinstance(n, ast.Call) and getattr(n.func, "id", None) == "open"]
    assert not opens
    # The output file is checked before the work starts, and written by the harness.
    names = [n.func.attr for n in ast.walk(tree) if isinstance(n, ast.Call) and isinstance(n.func, ast.Attribute)
             and getattr(n.func.value, "id", None) == "H"]
    assert "out_path" in names and "write_json" in names and "parser" in names


def test_harness_never_replaces_an_existing_result_without_overwrite(harness, tmp_path, capsys):
    args = Namespace(out=str(tmp_path), overwrite=False)
    path = harness.write_json(args, "x.json", {"rows": [1, 2]})
    data = json.loads(path.read_text())
    assert data["rows"] == [1, 2] and "environment" in data and data["environment"]["cpus"]
    with pytest.raises(SystemExit) as e:
        harness.write_json(args, "x.json", {"rows": [3]})
    assert e.value.code == 2 and "--overwrite" in capsys.readouterr().err
    assert json.loads(path.read_text())["rows"] == [1, 2]
    harness.write_json(Namespace(out=str(tmp_path), overwrite=True), "x.json", {"rows": [3]})
    assert json.loads(path.read_text())["rows"] == [3]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.json"]  # no temporary file left


def test_harness_refuses_a_file_as_out_folder(harness, tmp_path, capsys):
    f = tmp_path / "f.json"
    f.write_text("keep")
    with pytest.raises(SystemExit) as e:
        harness.out_path(Namespace(out=str(f), overwrite=True), "x.json")
    assert e.value.code == 2 and "is a file" in capsys.readouterr().err and f.read_text() == "keep"


def test_default_output_is_the_experiments_results_folder(harness):
    args = harness.parser("Doc line.\n\nmore").parse_args([])
    assert Path(args.out) == EXPERIMENTS / "results" and args.overwrite is False and args.blas_threads == "1"
