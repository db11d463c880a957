"""Every benchmark figure README.md and docs/ quote is the one stored in benchmarks/results.

The README's table is generated between markers by :mod:`optdesign.bench.published` (the
report writer rewrites it when it refreshes the committed results); the figures quoted in
prose are phrases rendered from the same results, which must appear in their files. A
refreshed result that changes a figure fails here with the text to put in its place, and
REPORT.md must be what the report writer makes of the stored results.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from optdesign.bench import SECTIONS, write_report
from optdesign.bench.published import (TABLE_BEGIN, TABLE_END, load_results, normalise, quoted_phrases,
                                       readme_table, replace_between)

ROOT = Path(__file__).resolve().parents[2]
BENCH = ROOT / "benchmarks"
RESULTS = load_results(BENCH)


def test_the_readme_table_is_the_one_generated_from_the_stored_results() -> None:
    readme = (ROOT / "README.md").read_text()
    assert readme.count(TABLE_BEGIN) == 1 and readme.count(TABLE_END) == 1
    want = replace_between(readme, TABLE_BEGIN, TABLE_END, readme_table(RESULTS))
    assert readme == want, ("README's benchmark table differs from the stored results; regenerate it: "
                            "python -c \"from pathlib import Path; from optdesign.bench.published import *; "
                            "update_readme(Path('README.md'), load_results(Path('benchmarks')))\"")
    table = readme[readme.index(TABLE_BEGIN):readme.index(TABLE_END)]
    # every row the stored results support is there, none from a result that is not stored
    rows = [ln for ln in table.splitlines() if ln.startswith("| ") and not ln.startswith("| case")]
    assert len(rows) >= 14
    for figure in ("every printed digit", "within 1.9 %", "0.1414 mm", "540.52", "537.32", "543.03",
                   "2.67 s at 20 poses", "in 0.25 s", "6.1-23.6 %", "0.40 s in `ur5-cell`", "0.51 s"):
        assert figure in table, figure      # the drifts once typed by hand, now read from the JSON


@pytest.mark.parametrize("doc, source, phrase", quoted_phrases(RESULTS),
                         ids=lambda x: x if isinstance(x, str) and len(x) < 30 else None)
def test_every_figure_quoted_in_prose_is_the_stored_one(doc: str, source: str, phrase: str) -> None:
    text = normalise((ROOT / doc).read_text())
    assert normalise(phrase) in text, f"{doc}: the figure from benchmarks/results/{source} now reads: {phrase!r}"


def test_every_quoted_document_has_its_phrases() -> None:
    """The prose figures come from four stored sections: none may go missing silently."""
    docs = {(d, s) for d, s, _ in quoted_phrases(RESULTS)}
    assert docs >= {("README.md", "speed.json"), ("docs/sequential.md", "sequential.json"),
                    ("docs/ordering.md", "ordering.json"), ("docs/cell.md", "cells.json")}


def test_a_missing_result_leaves_its_row_out_instead_of_an_old_figure() -> None:
    partial = {k: v for k, v in RESULTS.items() if k != "cells"}
    assert "| `ur5-cell`, " in readme_table(RESULTS) and "| `ur5-cell`, " not in readme_table(partial)
    assert not [p for p in quoted_phrases(partial) if p[1] == "cells.json"]


def test_report_md_is_what_the_report_writer_makes_of_the_stored_results(tmp_path: Path) -> None:
    (tmp_path / "results").mkdir()
    for name in SECTIONS:
        src = BENCH / "results" / f"{name}.json"
        if src.is_file():
            shutil.copy(src, tmp_path / "results" / src.name)
    shutil.copy(BENCH / "results" / "references.json", tmp_path / "results" / "references.json")
    got = write_report(tmp_path).read_text().splitlines()
    want = (BENCH / "REPORT.md").read_text().splitlines()
    # The version line names this interpreter and machine; every other line must be the same.
    skip = [i for i, ln in enumerate(want) if ln.startswith("optdesign ")]
    assert len(got) == len(want)
    for i, (a, b) in enumerate(zip(got, want)):
        if i not in skip:
            assert a == b, f"REPORT.md line {i + 1}: {b!r} != regenerated {a!r}"
    assert all(json.loads((tmp_path / "results" / f"{n}.json").read_text()) for n in SECTIONS
               if (BENCH / "results" / f"{n}.json").is_file())
