"""The package's import graph has no cycle and never imports against the layer order.

The graph is read from the source by AST (:mod:`.import_graph`): top-level and function-level
imports, relative and absolute, and the lazy-import strings of the registries, so a lazy import
cannot hide a dependency. The order is :data:`LAYERS`, explained in the README's Development
section: a module may import its own layer and the layers below it, never one above.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from .import_graph import cycle_edges, cycles, import_graph, imports_of, modules

PACKAGE = Path(__file__).resolve().parents[2] / "optdesign"

#: The layer order, lowest first: (layer, the top-level names under ``optdesign`` it holds).
#: ``""`` is the package itself (``optdesign/__init__.py``, the public facade).
LAYERS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("errors", ("errors",)),
    ("helpers", ("_validation", "_constraints", "_threads", "_interrupt", "_progress", "_lbfgsb", "limits")),
    ("formats", ("formats",)),
    ("criteria", ("criteria",)),
    ("models", ("models",)),
    ("kernels", ("kernels",)),
    ("values", ("plan", "result", "evaluation")),
    ("setup", ("cell", "motion", "prior", "task", "_station_choice")),
    ("candidates", ("candidates",)),
    ("patterns", ("patterns",)),
    ("solvers", ("solvers",)),
    ("io", ("io",)),
    ("facades", ("", "_design", "_augment", "_fewest", "_select", "_select_blocks", "_evaluate", "_certified_bounds", "simulate",
                 "_stations", "_station_placement", "_plot_numbers", "_plot_scene",
                 "plot", "ordering", "target", "_identify_fit", "identify", "_calibrated_file", "compensate",
                 "_synthetic_measurements", "_validation_design", "_identify_report")),
    ("entry points", ("cli", "bench", "__main__")),
)

#: Edges that break the rules, each with its reason; empty: the graph is one-way.
KNOWN_CYCLE_EDGES: set[tuple[str, str]] = set()
KNOWN_LAYER_EDGES: set[tuple[str, str]] = set()


def layer_of(module: str) -> int | None:
    """Index in :data:`LAYERS` of ``optdesign.X...`` by its top-level name ``X``; None if unplaced."""
    parts = module.split(".")
    top = parts[1] if len(parts) > 1 else ""
    return next((i for i, (_, names) in enumerate(LAYERS) if top in names), None)


def layer_violations(graph: dict[str, set[str]]) -> set[tuple[str, str]]:
    """Edges from a module to a module of a higher layer."""
    return {(a, b) for a, bs in graph.items() for b in bs
            if layer_of(a) is not None and layer_of(b) is not None and layer_of(b) > layer_of(a)}


@pytest.fixture(scope="module")
def graph() -> dict[str, set[str]]:
    return import_graph(PACKAGE)


def _show(edges: set[tuple[str, str]]) -> str:
    return "; ".join(f"{a} -> {b}" for a, b in sorted(edges))


def test_every_module_has_a_layer(graph):
    unplaced = sorted(m for m in graph if layer_of(m) is None)
    assert not unplaced, f"modules missing from LAYERS (add them where they belong): {unplaced}"


def test_layer_names_are_unique():
    names = [n for _, ns in LAYERS for n in ns]
    assert len(names) == len(set(names))


def test_no_new_cycle_or_layer_violation(graph):
    """Whatever is still being removed, nothing is added: every offending edge is a known one."""
    assert not cycle_edges(graph) - KNOWN_CYCLE_EDGES, _show(cycle_edges(graph) - KNOWN_CYCLE_EDGES)
    assert not layer_violations(graph) - KNOWN_LAYER_EDGES, _show(layer_violations(graph) - KNOWN_LAYER_EDGES)


@pytest.mark.xfail(bool(KNOWN_CYCLE_EDGES), strict=False,
                   reason="import cycles the redesign (issue 10) is removing: " + _show(KNOWN_CYCLE_EDGES))
def test_no_import_cycle(graph):
    found = cycles(graph)
    assert not found, f"import cycles: {found}; edges on them: {_show(cycle_edges(graph))}"


@pytest.mark.xfail(bool(KNOWN_LAYER_EDGES), strict=False,
                   reason="imports against the layer order the redesign (issue 10) is removing: "
                          + _show(KNOWN_LAYER_EDGES))
def test_imports_follow_the_layer_order(graph):
    bad = layer_violations(graph)
    assert not bad, f"imports of a higher layer: {_show(bad)}"


# -- the graph reader itself, on a hand-written package whose graph is known ---------------------
def test_import_graph_reads_every_kind_of_import(tmp_path):
    pkg = tmp_path / "pkg"
    (pkg / "sub").mkdir(parents=True)
    files = {
        "__init__.py": "from .a import f\n",
        "a.py": "import os\nfrom . import b\n\ndef f():\n    from .sub import deep  # lazy\n    return deep\n",
        "b.py": "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from .c import T\nelse:\n    import pkg.c\n",
        "c.py": "REGISTRY = {'x': 'pkg.sub.deep:thing', 'y': 'not a module: no', 'z': 'os.path:join'}\n",
        "sub/__init__.py": "",
        "sub/deep.py": "from .. import a\nfrom ..b import something\nfrom pkg.sub import nothing_here\n",
    }
    for name, text in files.items():
        (pkg / name).write_text(text)
    g = import_graph(pkg)
    assert g == {
        "pkg": {"pkg.a"},
        "pkg.a": {"pkg.b", "pkg.sub.deep"},
        "pkg.b": {"pkg.c"},  # the TYPE_CHECKING import is not an edge, the else branch is
        "pkg.c": {"pkg.sub.deep"},  # a lazy-import string of the package is
        "pkg.sub": set(),
        "pkg.sub.deep": {"pkg.a", "pkg.b", "pkg.sub"},
    }
    assert cycles(g) == [["pkg.a", "pkg.b", "pkg.c", "pkg.sub.deep"]]
    assert ("pkg.sub.deep", "pkg.sub") not in cycle_edges(g)
    assert imports_of("pkg.sub.deep", pkg / "sub" / "deep.py", modules(pkg)) == g["pkg.sub.deep"]
    del g["pkg.sub.deep"]
    assert cycles(g) == []


def test_layer_of_places_modules_by_their_top_level_name():
    order = [n for n, _ in LAYERS]
    assert LAYERS[layer_of("optdesign.solvers.nlp")][0] == "solvers"
    assert LAYERS[layer_of("optdesign")][0] == "facades"
    assert layer_of("optdesign.nowhere") is None
    assert order.index("patterns") < order.index("solvers") < order.index("io") < order.index("facades")
    assert layer_violations({"optdesign.criteria": {"optdesign.solvers"}, "optdesign.solvers": {"optdesign.criteria"}}) \
        == {("optdesign.criteria", "optdesign.solvers")}


def _readme_layers() -> list[tuple[str, set[str]]]:
    """The rows of the layer table in the README's Development section: (layer, module names)."""
    import re

    text = (PACKAGE.parent / "README.md").read_text(encoding="utf-8")
    table = text[text.index("| layer | modules | why here |"):]
    rows = []
    for line in table.splitlines()[2:]:
        if not line.startswith("|"):
            break
        layer, mods = (c.strip() for c in line.strip("|").split("|")[:2])
        names = set(re.findall(r"`([^`]+)`", mods)) | ({""} if "`optdesign` itself" in mods else set())
        rows.append((layer, names - {"optdesign"}))
    return rows


def test_the_readme_layer_table_is_LAYERS():
    """The order the README documents is the one this test enforces, row by row."""
    assert _readme_layers() == [(name, set(mods)) for name, mods in LAYERS]
