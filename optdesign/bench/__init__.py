"""The benchmark suite: ``python benchmarks/run.py [--quick] [--only NAME]`` or ``optdesign bench``.

Sections (each a module with ``NAME``, ``TITLE``, ``run(ctx) -> dict`` and
``markdown(data, baseline_s) -> str``):

* ``table1``  - the seed paper's Table 1 (proposed / regular / random plans) and a Monte-Carlo check
* ``fig1``    - the seed paper's Fig. 1 (2-dof arm, accuracy maps of a poor and the optimal plan)
* ``ladder``  - pattern-only vs numerically optimised plans as joint limits tighten
* ``scaling`` - time and efficiency as poses, links and candidates grow
* ``spatial`` - spatial arms (ur5, puma560) when shipped
* ``peers``   - FIGAROH's selection (optional extra) and a plain greedy vs optdesign
* ``ordering`` - the measuring run: designed order vs ordered vs nearest neighbour + 2-opt
* ``speed``   - auto and select against independent references (benchmarks/references/)
* ``cells``   - measuring cells: feasible plans, efficiency against the feasible-set bound
* ``sequential`` - augmenting measured poses, priors, fewest poses for a target, task accuracy
* ``calibration`` - identify and compensate speed, identified vs reported std, the outlier test, validation poses
* ``tracker`` - laser-tracker noise: tracker-aware vs isotropic plan, one vs two stations, chosen vs nearest station
* ``cells_real`` - real-URDF arms on a floor: time, efficiency, poses an independent check rejects

Each section writes ``results/NAME.json``; ``REPORT.md`` is regenerated from every
JSON file present, so ``--only NAME`` refreshes one section and keeps the rest.
Every time is also reported as a multiple of one ``evaluate`` call measured in
the same process (the baseline).

Where the output goes: ``optdesign bench`` and ``python benchmarks/run.py`` write into ``--out
DIR``, by default a new folder ``optdesign-bench-YYYYmmdd-HHMMSS`` in the current directory;
the committed ``benchmarks/REPORT.md`` and ``benchmarks/results/`` of a checkout are rewritten
only when ``--out`` names that folder.

A section that raises is named in one line (stderr and the report's "Failed sections") and
the others still run; the run then exits 1.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import json
import os
import platform
import sys
import time
from pathlib import Path
from typing import Iterator, Sequence

from .._threads import single_blas_thread
from ..formats.files import atomic_write
from .common import Context, jsonable, measure_baseline

__all__ = ["SECTIONS", "run_suite", "main", "default_out_dir", "checkout_dir", "resolve_out_dir",
           "write_report"]

SECTIONS = ("table1", "fig1", "ladder", "scaling", "spatial", "peers", "ordering", "speed", "cells",
            "sequential", "calibration", "tracker", "cells_real")


def default_out_dir(now: float | None = None, base: Path | None = None) -> Path:
    """A new folder ``optdesign-bench-YYYYmmdd-HHMMSS`` in ``base`` (the current directory).

    A folder of that name already there (two runs in the same second) gets ``-2``, ``-3``...:
    the default never writes into an existing folder.
    """
    stamp = time.strftime("%Y%m%d-%H%M%S", time.localtime(now))
    parent = Path.cwd() if base is None else Path(base)
    out, n = parent / f"optdesign-bench-{stamp}", 1
    while out.exists():
        n += 1
        out = parent / f"optdesign-bench-{stamp}-{n}"
    return out


def checkout_dir() -> Path | None:
    """The ``benchmarks/`` folder of the source checkout this package runs from (the committed
    report and references), or None for an installed package."""
    folder = Path(__file__).resolve().parents[2] / "benchmarks"
    return folder if (folder / "run.py").is_file() else None


def resolve_out_dir(out: str | os.PathLike[str] | None) -> Path:
    """The output folder of a run: ``out`` when given (created if missing), else a new default one.

    Raises
    ------
    InvalidInputError
        ``out`` (or a parent of it) is an existing file: the suite writes a folder
        (REPORT.md, results/, figures/), never one file.
    """
    from ..errors import InvalidInputError

    if out is None:
        return default_out_dir()
    path = Path(out)
    for p in (path, *path.parents):
        if p.exists() and not p.is_dir():
            raise InvalidInputError(f"--out {str(path)!r}: {str(p)!r} is a file; the benchmark suite "
                                    "writes a folder (REPORT.md, results/, figures/): give a directory.")
    return path


def _module(name: str):  # noqa: ANN202
    return importlib.import_module(f".{name}", __name__)


def run_suite(quick: bool = False, only: Sequence[str] | None = None, out_dir: Path | None = None,
              seed: int = 0, verbose: bool = True) -> dict[str, dict]:
    """Run the sections (all, or ``only``), write their JSON and regenerate REPORT.md."""
    from ..errors import InvalidInputError

    names = list(only) if only else list(SECTIONS)
    bad = [n for n in names if n not in SECTIONS]
    if bad:
        raise InvalidInputError(f"unknown benchmark section(s) {', '.join(bad)}; known: {', '.join(SECTIONS)}.")
    out = resolve_out_dir(out_dir)
    ctx = Context(quick=quick, out_dir=out, seed=seed, verbose=verbose)
    ctx.results_dir.mkdir(parents=True, exist_ok=True)
    ctx.figures_dir.mkdir(parents=True, exist_ok=True)
    # One BLAS thread for the whole run, as benchmarks/run.py gets from its environment: the suite
    # times small matrices, where BLAS threads only add synchronisation and erratic timings.
    with single_blas_thread():
        done = _run_sections(ctx, names)
    failed = failures(done)
    write_report(out, failed=failed)     # adds the sections whose report writer failed
    for name, msg in failed.items():
        if name in done:
            done[name]["error"] = msg
    return done


def clear_memory_caches() -> None:
    """Forget what this process keeps in memory between calls: relaxation bounds, engines,
    evaluate's certified bounds, select's and the box searches' relaxations and the cells'
    NLP rows (the disk cache is left as it is)."""
    from .. import _certified_bounds
    from ..candidates import pipeline, pipeline_box
    from ..solvers import feasibility, relax_cache
    from ..solvers.nlp.engine import clear_engines

    relax_cache.clear_cache()
    clear_engines()
    _certified_bounds._clear_memory()
    pipeline._RELAXED.clear()
    pipeline_box._BOXED.clear()
    feasibility._CACHE.clear()


@contextlib.contextmanager
def fresh_caches(stop_background: bool = False) -> Iterator[None]:
    """A new, empty on-disk cache (:mod:`optdesign.formats.cache`) in a temporary folder and
    nothing in memory: what runs inside starts as a first run on this machine, whatever earlier
    runs or sections stored (bounds, compiled kernels), and the user's cache is untouched.
    Kernels a run starts compiling serve the runs after it inside the block.

    At the end the background work the block started (kernel builds, tight bounds) is waited
    for, or with ``stop_background`` (a quick run, which reads neither) stopped.
    """
    import tempfile

    from ..formats.cache import CACHE_ENV
    from ..kernels import compiled
    from ..solvers import relax_cache

    old = os.environ.get(CACHE_ENV)
    compiled.wait()
    relax_cache.wait()
    with tempfile.TemporaryDirectory(prefix="optdesign-bench-cache-", ignore_cleanup_errors=True) as folder:
        os.environ[CACHE_ENV] = folder
        clear_memory_caches()
        try:
            yield
        finally:
            if stop_background:
                stop_background_work()
            compiled.wait()           # no build may write into the folder once it is gone
            relax_cache.wait()
            clear_memory_caches()
            if old is None:
                os.environ.pop(CACHE_ENV, None)
            else:
                os.environ[CACHE_ENV] = old


def stop_background_work() -> None:
    """Stop the kernel builds and background bounds this process started and that still run.

    Each runs in a process group of its own (``formats.background.BACKGROUND``: a shell and
    its compiler, or a Python process), so the group is signalled: nothing of it is left writing.
    """
    from ..formats import background

    background.stop()


def _run_sections(ctx: Context, names: list[str]) -> dict[str, dict]:
    """The baseline, then each section: its JSON written as soon as it is done.

    A section that raises is named in one line and the others still run: its entry in the
    returned dict is ``{"error": "..."}`` and no JSON is written for it (a result stored
    earlier in the folder is left as it was).
    """
    ctx.baseline_s = measure_baseline()
    ctx.log(f"baseline: one evaluate call of paper-6dof (12 poses) = {ctx.baseline_s * 1e6:.1f} us")
    done: dict[str, dict] = {}
    for name in names:
        mod = _module(name)
        ctx.log(f"[{name}] {mod.TITLE}")
        t0, c0 = time.perf_counter(), _cpu_time()
        try:
            # Every section starts cold: its figures do not depend on the others. A quick run does
            # not wait for the background work its runs start (-O2 kernels, tight bounds).
            with fresh_caches(stop_background=ctx.quick):
                data = mod.run(ctx)
        except Exception as e:  # noqa: BLE001 - one failing section never loses the others
            msg = f"{type(e).__name__}: {e}".splitlines()[0]
            ctx.log(f"[{name}] FAILED after {time.perf_counter() - t0:.1f} s: {msg}")
            done[name] = {"error": msg}
            continue
        data["elapsed_s"] = time.perf_counter() - t0
        data["cpu_s"] = _cpu_time() - c0
        data["quick"] = ctx.quick
        data["baseline_s"] = ctx.baseline_s
        data["seed"] = ctx.seed
        data["generated"] = time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime())
        # Timings of a loaded machine are not comparable in absolute terms: record the load beside them.
        data["load_avg_1min"] = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
        data["cpus"] = os.cpu_count()
        data["blas_threads"] = os.environ.get("OPENBLAS_NUM_THREADS", "1 (threadpoolctl)")
        atomic_write(ctx.results_dir / f"{name}.json", json.dumps(jsonable(data), indent=1) + "\n")
        ctx.log(f"[{name}] done in {data['elapsed_s']:.1f} s ({data['cpu_s']:.1f} s CPU)")
        done[name] = data
    return done


def _cpu_time() -> float:
    """CPU seconds of this process and of its finished children (the forked bound processes,
    compilers): on a shared machine the wall time says little, the CPU time what the run cost."""
    t = os.times()
    return t.user + t.system + t.children_user + t.children_system


def failures(done: dict[str, dict]) -> dict[str, str]:
    """The sections of a :func:`run_suite` result that failed, with their one-line error."""
    return {name: d["error"] for name, d in done.items() if "error" in d}


def write_report(out_dir: Path, failed: dict[str, str] | None = None) -> Path:
    """REPORT.md from every ``results/*.json`` present.

    ``failed`` (section -> one-line error) names the sections that failed in this run; a
    section whose report writer raises is reported as such, added to ``failed`` (when given),
    and the others are still written.
    """
    import optdesign

    parts = ["# optdesign benchmark report", "",
             "Generated by `python benchmarks/run.py` (or `optdesign bench`) from `results/*.json`; "
             "do not edit by hand. Units: mm and mdeg in the tables, SI in the JSON.", ""]
    parts.append(f"optdesign {optdesign.__version__}, Python {platform.python_version()}, "
                 f"{platform.machine()}; methods registered: {', '.join(optdesign.available_methods()) or 'none'}.")
    loaded = {}
    for name in SECTIONS:
        path = out_dir / "results" / f"{name}.json"
        if path.is_file():
            loaded[name] = json.loads(path.read_text())
    failed = {} if failed is None else failed
    try:
        summary = _summary(loaded)
    except Exception as e:  # noqa: BLE001 - a bad stored result loses the summary, not the report
        summary = [f"- (summary not available: {type(e).__name__}: {e})"]
    if summary:
        parts += ["", "## Summary", ""] + summary
    body = []
    for name, d in loaded.items():
        mod = _module(name)
        try:
            text = mod.markdown(d, d["baseline_s"])
        except Exception as e:  # noqa: BLE001 - one section's writer never loses the others
            failed.setdefault(name, f"report writer: {type(e).__name__}: {e}".splitlines()[0])
            text = f"**The report writer of this section failed** on its stored result: {failed[name]}"
        cpu = f" ({d['cpu_s']:.1f} s CPU)" if d.get("cpu_s") is not None else ""
        body += ["", f"## {mod.TITLE}", "",
                  f"_{'quick' if d.get('quick') else 'full'} run, {d.get('generated', '?')}, "
                  f"{d.get('elapsed_s', 0):.1f} s{cpu}; baseline one evaluate call = "
                  f"{d['baseline_s'] * 1e6:.1f} us; seed {d.get('seed', 0)}; load average "
                  f"{d.get('load_avg_1min') or float('nan'):.1f} on {d.get('cpus', '?')} CPUs; BLAS threads "
                  f"{d.get('blas_threads', '?')}._", "", text]
    if failed:
        parts += ["", "## Failed sections", ""] + [f"- `{n}`: {msg}" for n, msg in failed.items()]
    parts += body
    report = out_dir / "REPORT.md"
    atomic_write(report, "\n".join(parts) + "\n")
    home = checkout_dir()
    if home is not None and Path(out_dir).resolve() == home.resolve():
        # The committed results changed: the README's table of figures follows them.
        from .published import load_results, update_readme

        update_readme(home.parent / "README.md", load_results(home))
    return report


def _summary(r: dict[str, dict]) -> list[str]:
    """Headline figures of the sections present."""
    out = []
    if "table1" in r:
        d = r["table1"]
        cols, paper = d["columns"], d["paper"]
        worst = max(abs(cols[k][c][i] - paper[k][c][i]) / paper[k][c][i]
                    for k in ("regular", "random") for c in ("dq_mdeg", "dL_mm") for i in range(6))
        mc = d["monte_carlo"]
        out.append(f"- Table 1: proposed column equal to the paper's printed digits; regular and random "
                   f"columns ({d['draws']['regular']['draws']} draws each) within {worst * 100:.1f}% of the "
                   f"paper; rho_max row reproduced as the lever-arm sum ({cols['proposed']['rho_lever_mm']:.3f}, "
                   f"{cols['regular']['rho_lever_mm']:.3f}, {cols['random']['rho_lever_mm']:.3f} mm vs 0.61, "
                   f"0.88, 0.96).")
        out.append(f"- Monte-Carlo ({mc['runs']} calibrations, nonlinear least squares): empirical/predicted "
                   f"std within {mc['max_dev'] * 100:.1f}% for every parameter (one ratio's standard error "
                   f"{mc['ratio_se'] * 100:.1f}%), {mc['time_per_run_s'] * 1e3:.2f} ms per calibration.")
    if "fig1" in r:
        d = r["fig1"]
        out.append(f"- Fig. 1: worst-case rho {d['worst_mm']['optimal']:.4f} mm for the optimal 2-dof plan "
                   f"(paper 0.14) and {d['worst_mm']['poor']:.2f} mm for two poses with elbows "
                   f"{d['poor_delta_deg']:.0f} deg apart (paper 2.29).")
    if "ladder" in r:
        d = r["ladder"]
        wins = [f"{c['case']}/{c['criterion']}: {' = '.join(c.get('winners') or [c['winner']])}"
                for c in d["cases"] if c.get("winner")]
        miss = f" (not run: {', '.join(d['methods_missing'])})" if d["methods_missing"] else ""
        out.append(f"- Limits ladder winners{miss}: " + "; ".join(wins) + ".")
    if "peers" in r:
        d = r["peers"]
        out.append(f"- Peers on {d['N']} candidates of {d['arm']}: FIGAROH "
                   f"{'ran' if d['figaroh'] == 'ok' else 'unavailable (' + d['figaroh'] + ')'}"
                   + (f", SOCP {d['figaroh_time_s']:.1f} s" if d["figaroh"] == "ok" else "") + ".")
    return out


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--quick", action="store_true",
                   help="smaller sizes, one repetition, spatial sections on one robot (about a minute)")
    p.add_argument("--only", action="append", metavar="NAME", choices=SECTIONS,
                   help=f"run only this section (repeatable): {', '.join(SECTIONS)}")
    p.add_argument("--out", metavar="DIR",
                   help="output folder (default: a new optdesign-bench-YYYYmmdd-HHMMSS in the current "
                        "directory; in a source checkout, --out benchmarks refreshes the committed report)")
    p.add_argument("--seed", type=int, default=0, help="base seed (default 0)")


def main(argv: Sequence[str] | None = None) -> int:
    """``benchmarks/run.py``: the same run as ``optdesign bench``, the same defaults.

    Without ``--out`` a new folder in the current directory; the committed report of a
    checkout is refreshed only when ``--out`` names its ``benchmarks/`` folder.
    """
    from ..errors import InvalidInputError

    p = argparse.ArgumentParser(prog="benchmarks/run.py", description="optdesign benchmark suite")
    add_arguments(p)
    args = p.parse_args(argv)
    try:
        out = resolve_out_dir(args.out)
        done = run_suite(quick=args.quick, only=args.only, out_dir=out, seed=args.seed)
    except InvalidInputError as e:
        sys.stderr.write(f"error: {e}\n")
        return 2
    sys.stderr.write(f"report: {out / 'REPORT.md'}\n")
    return report_failures(done)


def report_failures(done: dict[str, dict]) -> int:
    """One stderr line per failed section; the exit code of a run (1 when any failed, else 0)."""
    bad = failures(done)
    for name, msg in bad.items():
        sys.stderr.write(f"error: benchmark section {name} failed: {msg}\n")
    return 1 if bad else 0
