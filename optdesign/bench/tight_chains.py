"""Random planar chains with tight joint limits (Rule 2), deterministic from a seed.

Under Rule 2 (joint ranges below pi) no geometric pattern reaches Hadamard's bound and the
optimum puts the narrow joints at limit vertices, a combinatorial search: these chains are
where ``auto`` can stop short of the best plan. :func:`generate` draws them (4-8 links,
several ranges below pi, criteria D and A, a few pose counts); the best plans that an
independent multistart finds for them are stored by
``benchmarks/references/make_tight_chains.py`` in ``results/tight_chains.json``, which the
tests and the ``ladder`` section read (:func:`load_references`), so that no one recomputes
the thousands of starts.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..models import PlanarModel

__all__ = ["TightChain", "generate", "chain", "load_references", "REFERENCES_FILE"]

#: The file of the multistart references, under a ``results`` folder.
REFERENCES_FILE = "tight_chains.json"
#: Joint noise of every generated chain, m (the paper arm's).
NOISE_STD_M = 1e-4


@dataclass(frozen=True)
class TightChain:
    """One generated case: the chain, the criterion and the pose count."""

    key: str
    seed: int
    index: int
    model: PlanarModel
    criterion: str
    poses: int


def _draw(rng: np.random.Generator, name: str) -> PlanarModel:
    """One chain: 4-8 links of 0.3-1.5 m; at least two joints narrower than pi (ranges 40-170
    deg), the others 190-360 deg, each range at a random place in [-pi, pi] (or [0, 2 pi])."""
    n = int(rng.integers(4, 9))
    lengths = np.round(rng.uniform(0.3, 1.5, size=n), 3)
    n_narrow = int(rng.integers(2, n + 1))
    narrow = rng.permutation(n) < n_narrow
    width = np.where(narrow, rng.uniform(40.0, 170.0, size=n), rng.uniform(190.0, 360.0, size=n))
    width = np.radians(np.round(width))
    centre = np.radians(np.round(rng.uniform(-180.0, 180.0, size=n)))
    lo = np.clip(centre - width / 2, -math.pi, math.pi - width)
    return PlanarModel(lengths, lo, lo + width, NOISE_STD_M, name=name)


def chain(seed: int, index: int) -> TightChain:
    """The ``index``-th case of :func:`generate` for ``seed`` (drawn from its own stream, so
    that a case does not depend on how many come before it)."""
    rng = np.random.default_rng([int(seed), int(index)])
    model = _draw(rng, f"tight-{seed}-{index}")
    crit = "DA"[int(rng.integers(2))]
    n = model.n_joints
    # from the fewest poses that identify the 2n parameters (n, two rows each) to twice that
    poses = int(rng.choice([n + 1, n + n // 2, 2 * n]))
    return TightChain(f"{seed}/{index}", int(seed), int(index), model, crit, poses)


def generate(seed: int, count: int) -> list[TightChain]:
    """``count`` random tight-limit cases, the same for the same seed."""
    return [chain(seed, i) for i in range(int(count))]


def load_references(results_dir: str | Path | None = None) -> dict[str, Any]:
    """``tight_chains.json`` from ``results_dir``, else from the source checkout's
    ``benchmarks/results`` (empty when neither has it)."""
    from . import checkout_dir

    home = checkout_dir()
    for folder in (results_dir, None if home is None else home / "results"):
        if folder is None:
            continue
        path = Path(folder) / REFERENCES_FILE
        if path.is_file():
            return json.loads(path.read_text())
    return {"cases": {}}


def fraction(criterion: str, log_det: float, a_value: float, ref: dict[str, Any], p: int) -> float:
    """A plan's fraction of the reference: ``exp((ld - ld_ref) / p)`` (D) or ``a_ref / a`` (A)."""
    if criterion == "D":
        return float(np.exp((log_det - ref["log_det"]) / p))
    return float(ref["a_value"] / a_value)


#: The efforts the bench compares with the references: the default and effort 2.
EFFORTS = (1, 2)
#: Chains the bench runs: every stored one (at most 40); --quick: a small A case (about a second).
BENCH_CHAINS, QUICK_KEYS = 40, ("0/4",)


def bench(ctx: Any) -> dict[str, Any]:
    """auto at the default effort and at effort 2 on the first stored chains, against their
    multistart references: fraction of the reference and wall time, with a summary per effort."""
    from .common import run_method

    refs = load_references(ctx.results_dir)
    stored = refs.get("cases", {})
    keys = [k for k in QUICK_KEYS if k in stored] if ctx.quick else list(stored)[:BENCH_CHAINS]
    rows = []
    for key in keys:
        s, i = (int(t) for t in key.split("/"))
        case, ref = chain(s, i), stored[key]
        row: dict[str, Any] = {"key": key, "links": case.model.n_joints, "criterion": case.criterion,
                               "poses": case.poses, "reference_starts": ref.get("runs")}
        for effort in EFFORTS:
            ctx.log(f"  ladder: tight chain {key}, effort {effort}")
            r = run_method(case.model, case.poses, "auto", case.criterion, seed=ctx.seed, effort=effort)
            ok = r.get("q") is not None
            row[f"fraction_e{effort}"] = (fraction(case.criterion, r["log_det"], r["a_value"], ref,
                                                   case.model.n_params) if ok else None)
            row[f"time_s_e{effort}"] = r["time_s"]
        rows.append(row)
    summary = {}
    for effort in EFFORTS:
        f = [r[f"fraction_e{effort}"] for r in rows if r[f"fraction_e{effort}"] is not None]
        t = [r[f"time_s_e{effort}"] for r in rows]
        summary[str(effort)] = {"min_fraction": min(f) if f else None,
                                "reached_1e-6": sum(x >= 1 - 1e-6 for x in f),
                                "within_1e-4": sum(x >= 1 - 1e-4 for x in f), "n": len(rows),
                                "median_time_s": float(np.median(t)) if t else None}
    return {"references_generated": refs.get("generated"), "references_budget_cpu_s": refs.get("budget_cpu_s"),
            "rows": rows, "summary": summary}
