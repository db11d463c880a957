"""Candidate-based design: candidate poses, and exact designs on (N, r, p) blocks with a certificate.

No robot model and no user-facing validation inside (the facades check their inputs): this
package imports only :mod:`optdesign.criteria`, the error types and the BLAS-thread guard.

Modules, in pipeline order:

* :mod:`.poses` -- candidate poses in a joint box (grid, vertices, random), an optional
  feasibility filter, and their blocks for a model (:func:`make_candidates`);
* :mod:`.settings` -- :class:`CandidateSettings`, the one place of every default;
* :mod:`.scaling` -- the block normalisation and the way back to the caller's units;
* :mod:`.relax` -- the approximate design (barrier Newton with column generation, or cvxpy);
* :mod:`.certificate` -- Kiefer-Wolfowitz bounds from any weights, with a prior too;
* :mod:`.rounding` -- efficient rounding of weights to k distinct candidates;
* :mod:`.exchange` and :mod:`.swap_kernels` -- greedy build-up and Fedorov exchange;
* :mod:`.box` -- the continuous box: sensitivity search, box certificate, polish;
* :mod:`.large` -- chunked passes and screening for very many candidates;
* :mod:`.pipeline` and :mod:`.pipeline_box` -- :func:`design_on_blocks` and :func:`design_in_box`.
"""

from __future__ import annotations

from .pipeline import ENGINE_METHODS, EngineOutcome, design_on_blocks
from .pipeline_box import design_in_box
from .poses import (KINDS, Candidates, apply_feasible, box_poses, grid_poses, make_candidates,
                    random_box_poses, vertex_poses)
from .scaling import Scale, normalise
from .settings import CONSTRAINTS, CandidateSettings

__all__ = ["CandidateSettings", "CONSTRAINTS", "design_on_blocks", "design_in_box",
           "EngineOutcome", "ENGINE_METHODS", "Candidates", "KINDS", "box_poses", "grid_poses",
           "vertex_poses", "random_box_poses", "make_candidates", "apply_feasible", "Scale",
           "normalise"]
