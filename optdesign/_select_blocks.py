"""The checks of :func:`optdesign.select`'s blocks: one chunked scan, no copy, internal rescaling.

The blocks of 10^6 UR5 candidates are 600 MB: they are scanned in chunks (finite entries,
the largest magnitude) and never copied when they are float64 already. Blocks far from unit
magnitude (1e200, 1e-200) would overflow or underflow the information matrix: they are
multiplied by a power of two (exact) before the design, which does not depend on a common
factor, and the value and bounds go back to the caller's units (:func:`unscaled`).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
from numpy.typing import NDArray

from . import criteria as C
from ._validation import check_array
from .candidates import EngineOutcome
from .errors import InvalidInputError

__all__ = ["check_blocks", "unscaled", "base_parameters", "BaseParameters"]

Array = NDArray[np.float64]

#: Candidates per chunk of the scan of the blocks (no temporary of the whole array).
_SCAN_CHUNK = 65_536
#: Largest |entry| kept as given: beyond (or below 1 / this), the blocks are rescaled by a
#: power of two before the design, so that their information matrix neither overflows nor
#: underflows (the design does not depend on a common factor of the blocks).
_SAFE_ENTRY = 1e100


def check_blocks(blocks: Any, where: str) -> tuple[Array, int]:
    """The blocks as (N, r, p) float64 (the caller's array itself when it is one: 10^6 UR5
    blocks are 600 MB) and ``e``: the returned blocks are the caller's times ``2^-e``."""
    if isinstance(blocks, (list, tuple)):
        try:
            arrs = [np.atleast_2d(np.asarray(b, dtype=float)) for b in blocks]
        except (TypeError, ValueError):
            raise InvalidInputError(f"The 'blocks' parameter of {where} must be an (N, r, p) array "
                                    f"or a list of (r, p) arrays of numbers.") from None
        if not arrs or len({a.shape for a in arrs}) != 1:
            raise InvalidInputError(f"The 'blocks' parameter of {where} must be a non-empty list of "
                                    f"(r, p) arrays of one shape.")
        blocks = np.stack(arrs)
    if isinstance(blocks, np.ndarray) and blocks.dtype == np.float64:
        arr = blocks
        bad, big = _scan(arr)
        if bad:
            raise InvalidInputError(f"The 'blocks' parameter of {where} must hold finite numbers "
                                    f"only; found {bad} non-finite value(s).")
    else:
        arr = check_array(blocks, "blocks", where)  # rejects complex values (never cut to the real part)
        big = float(np.max(np.abs(arr))) if arr.size else 0.0
    if arr.ndim == 2:
        arr = arr[:, None, :]
    if arr.ndim != 3 or min(arr.shape) == 0:
        raise InvalidInputError(f"The 'blocks' parameter of {where} must be an (N, r, p) array; "
                                f"got shape {arr.shape}.")
    e = 0
    if big > _SAFE_ENTRY or 0.0 < big < 1.0 / _SAFE_ENTRY:
        e = int(np.frexp(big)[1])
        arr = np.ldexp(arr, -e)                 # exact: a power of two
    return arr, e


def _scan(B: Array) -> tuple[int, float]:
    """(number of non-finite entries, largest |entry|), in chunks."""
    bad, big = 0, 0.0
    for s in range(0, B.shape[0], _SCAN_CHUNK):
        c = B[s:s + _SCAN_CHUNK]
        if not np.isfinite(c).all():
            bad += int(np.count_nonzero(~np.isfinite(c)))
            continue
        if c.size:
            big = max(big, float(c.max()), -float(c.min()))
    return bad, big


def unscaled(out: EngineOutcome, e: int, crit: C.Criterion, p: int, where: str) -> EngineOutcome:
    """The outcome of blocks times ``2^-e`` in the caller's units (information times 4^e)."""
    if e == 0:
        return out
    shift = 2.0 * e * p * np.log(2.0)
    b = out.bounds
    with np.errstate(over="ignore", under="ignore"):
        value = out.value + shift if crit.name == "D" else float(np.ldexp(out.value, -2 * e))
        a_min = float(np.ldexp(b.a_min, -2 * e)) if b.a_min > 0 else b.a_min
    if crit.name != "D" and not (np.isfinite(value) and value > 0):
        raise InvalidInputError(f"The 'blocks' parameter of {where}: the A-value of these blocks "
                                f"({out.value:.3g} x 2^{-2 * e}) is outside the range of floating "
                                "point numbers; use the D-criterion or rescale the blocks.")
    bounds = dataclasses.replace(b, log_det_max=b.log_det_max + shift, a_min=a_min,
                                 linear_min={})
    return dataclasses.replace(out, value=float(value), bounds=bounds)


@dataclasses.dataclass(frozen=True, eq=False)
class BaseParameters:
    """The identifiable columns of candidate blocks (:func:`base_parameters`).

    Attributes
    ----------
    index : ndarray (rank,) of int
        The columns kept (sorted): a basis of what the candidates together can identify.
    rank : int
    names : tuple of str or None
        The names of the kept columns, when names were given.
    dropped : ndarray of int
        The other columns: each is a combination of the kept ones (their effect on every
        candidate's rows is that combination's, to ``tol``).
    combination : ndarray (rank, p)
        ``B[..., dropped] = B[..., index] @ combination[:, dropped]`` (identity on ``index``).
    """

    index: NDArray[np.int64]
    rank: int
    names: tuple[str, ...] | None
    dropped: NDArray[np.int64]
    combination: Array

    def reduce(self, blocks: Array) -> Array:
        """The blocks (N, r, p) restricted to the base columns (N, r, rank)."""
        return np.asarray(blocks, dtype=float)[..., self.index]


def base_parameters(blocks: Array, names: Any = None, tol: float = 1e-8) -> BaseParameters:
    """The base parameters of candidate blocks: columns that the candidates can identify.

    Column-pivoted QR (the method of :func:`optdesign.models.identifiability_report`) of
    all the candidates' rows, columns scaled to unit norm so that their units do not
    matter (computed in chunks: the triangular factor of the rows so far and the next
    chunk, then the pivoted QR of that factor): a pivot
    ``|R_ii| < tol |R_00|`` ends the rank. ``select(blocks, k, reduce=True)`` designs on the
    kept columns.

    Parameters
    ----------
    blocks : array (N, r, p)
    names : sequence of p str, optional
    tol : float
        Relative pivot tolerance, in (0, 1).

    Returns
    -------
    BaseParameters
    """
    from scipy.linalg import qr, solve_triangular

    where = "base_parameters"
    B, _ = check_blocks(blocks, where)
    p = B.shape[2]
    tol = float(check_array(tol, "tol", where, ndim=0))
    if not 0.0 < tol < 1.0:
        raise InvalidInputError(f"The 'tol' parameter of {where} must be in (0, 1). Got {tol!r} instead.")
    if names is not None:
        if isinstance(names, str) or not hasattr(names, "__len__"):
            raise InvalidInputError(f"The 'names' parameter of {where} must be a sequence of {p} "
                                    f"names. Got {names!r} instead.")
        names = tuple(str(n) for n in names)
        if len(names) != p:
            raise InvalidInputError(f"The 'names' parameter of {where} must hold {p} names (one per "
                                    f"column); got {len(names)}.")
    N, r, _ = B.shape
    d = np.sqrt(np.einsum("nrp,nrp->p", B, B))
    s = np.where(d > 0, d, 1.0)
    # The triangular factor of all rows in chunks (TSQR: R of [R; next rows]), as accurate as
    # a QR of the stacked rows (the information matrix itself would square the condition).
    R0 = np.zeros((0, p))
    for i in range(0, N, _SCAN_CHUNK):
        rows = B[i:i + _SCAN_CHUNK].reshape(-1, p) / s
        R0 = qr(np.vstack([R0, rows]), mode="r")[0][:p]
    _, R, piv = qr(R0, pivoting=True)
    rd = np.abs(np.diag(R))
    rank = int(np.sum(rd > tol * rd[0])) if rd.size and rd[0] > 0 else 0
    if rank == 0:
        raise InvalidInputError(f"The 'blocks' parameter of {where} is zero: no column can be identified.")
    keep, drop = piv[:rank], piv[rank:]
    beta = solve_triangular(R[:rank, :rank], R[:rank, rank:]) if drop.size else np.zeros((rank, 0))
    beta = beta / s[keep][:, None] * s[drop][None, :]               # back to the caller's units
    order = np.argsort(keep)
    K = np.zeros((rank, p))
    K[np.arange(rank), keep[order]] = 1.0
    K[:, drop] = beta[order]
    idx = np.sort(keep)
    return BaseParameters(index=idx, rank=rank, names=None if names is None else
                          tuple(names[j] for j in idx), dropped=np.sort(drop), combination=K)
