"""The benchmark suite scores every method against the same tightest bound a Result would use."""

from __future__ import annotations

import optdesign
from optdesign.bench.common import tightest_bounds
from optdesign.criteria import Bounds
from optdesign.evaluation import default_bounds


def test_tightest_bounds_takes_each_component_from_the_tightest_source() -> None:
    model = optdesign.load_example("paper-6dof")
    had = default_bounds(model, 12)
    # A relaxation bound that is tighter on D but looser on A than Hadamard's closed form.
    relax = Bounds(had.log_det_max - 1.0, had.a_min / 2.0, "relaxation")
    got = tightest_bounds(model, 12, [{"bounds": relax}, {"bounds": None}, {}])
    assert got.log_det_max == had.log_det_max - 1.0 and got.a_min == had.a_min
    assert got.source == "D: relaxation; A: hadamard"
    assert tightest_bounds(model, 12, []) == had


def test_fresh_caches_start_each_section_cold_and_restore_the_users_cache(monkeypatch, tmp_path) -> None:  # noqa: ANN001
    """A section's figures must not depend on what earlier sections stored: inside
    ``fresh_caches`` the disk cache is a new empty folder and a stored relaxation is not in
    memory; afterwards the caller's cache setting is back and the folder is gone."""
    from optdesign.bench import fresh_caches
    from optdesign.criteria.criterion import get
    from optdesign.formats import cache
    from optdesign.solvers.relax_cache import relaxation_design

    monkeypatch.setenv(cache.CACHE_ENV, str(tmp_path))
    model = optdesign.load_example("ur5")
    opts = {"box_rounds": 0, "n_candidates": 200, "box_starts": 1, "starts": 1}
    _, cached = relaxation_design(model, 12, get("D"), opts)
    assert cached is False and relaxation_design(model, 12, get("D"), opts)[1] is True
    with fresh_caches():
        folder = cache.cache_dir()
        assert folder is not None and folder != tmp_path and not any(folder.iterdir())
        assert relaxation_design(model, 12, get("D"), opts)[1] is False  # computed again
    assert cache.cache_dir() == tmp_path and not folder.exists()
    assert relaxation_design(model, 12, get("D"), opts)[1] is True  # the user's cache kept


def test_speed_table_shows_first_and_later_runs() -> None:
    from optdesign.bench import speed

    row = {"row": "ur5, auto D", "poses": 12, "status": "converged", "of_best_known": 0.99912,
           "first_time_s": 6.25, "first_time_x": 5000.0, "time_s": 1.5, "time_x": 1200.0, "same_plan": True,
           "bound_looseness": 4.6e-4, "target": "< 1 s"}
    text = speed.markdown({"auto": [row], "select": {"N": 10, "arm": "ur10", "target_s": 0.3, "rows": []},
                           "approx_gaps": {}}, 1e-3)
    line = next(ln for ln in text.splitlines() if ln.startswith("| ur5, auto D"))
    assert [c.strip() for c in line.strip("|").split("|")] == [
        "ur5, auto D", "12", "converged", "0.99912", "6.25", "5000", "1.50", "1200", "yes", "4.60e-04", "< 1 s"]


def test_a_run_in_a_new_folder_finds_the_checkouts_references(tmp_path) -> None:  # noqa: ANN001
    """``optdesign bench --only speed`` writes a new folder: the speed rows must still be scored
    against the committed references of the checkout (not against none)."""
    import json

    from optdesign.bench import checkout_dir
    from optdesign.bench.common import Context
    from optdesign.bench.speed import load_references

    home = checkout_dir()
    assert home is not None and (home / "results" / "references.json").is_file()
    refs = load_references(Context(quick=True, out_dir=tmp_path, verbose=False))
    assert refs == json.loads((home / "results" / "references.json").read_text()) and refs["approx"]
