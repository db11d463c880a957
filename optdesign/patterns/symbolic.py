"""Plans whose entries are linear forms in free angles: the paper's patterns written symbolically.

An entry such as ``delta + beta1 - beta2 + pi`` is stored as a constant (in
units of pi) and one integer coefficient per free angle, so a
:class:`SymbolicPlan` is a plain array ``forms`` of shape (m, n, 1 + S).
Composition, permutation and superposition are the array operations of
:mod:`optdesign.patterns.properties`, applied to ``forms``; evaluating the
free angles is one matrix product.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from fractions import Fraction
from typing import Mapping, Sequence

import numpy as np
from numpy.typing import NDArray

from .._validation import readonly
from ..errors import InvalidInputError
from . import properties

__all__ = ["SymbolicPlan", "display_name"]

_GREEK = {"alpha": "α", "beta": "β", "gamma": "γ", "delta": "δ", "chi": "χ", "phi": "φ",
          "psi": "ψ", "omega": "ω", "eta": "η", "theta": "θ"}
_TERM = re.compile(r"^(?:(?P<num>\d+)?pi(?:/(?P<den>\d+))?|(?P<int>\d+)|(?P<sym>[A-Za-z_][\w.]*))$")


def display_name(symbol: str) -> str:
    """``"B.beta1"`` -> ``"β1_B"``: Greek letter, index, then the block it belongs to.

    Alphas keep no block tag (``"A.alpha2"`` -> ``"α2"``).
    """
    block, _, local = symbol.rpartition(".")
    m = re.match(r"^([A-Za-z]+)(\d*)$", local)
    text = local if m is None else _GREEK.get(m.group(1), m.group(1)) + m.group(2)
    # Only the first chain's alphas survive a composition: they need no block tag.
    return f"{text}_{block}" if block and not local.startswith("alpha") else text


def _parse_entry(text: str) -> tuple[Fraction, dict[str, int]]:
    const, coefs = Fraction(0), {}
    tokens = re.findall(r"[+-]?[^+-]+", text.replace(" ", ""))
    if not tokens:
        raise ValueError(f"empty pattern entry {text!r}")
    for tok in tokens:
        sign = -1 if tok[0] == "-" else 1
        m = _TERM.match(tok.lstrip("+-"))
        if m is None:
            raise ValueError(f"cannot read term {tok!r} of pattern entry {text!r}")
        if m.group("sym"):
            coefs[m.group("sym")] = coefs.get(m.group("sym"), 0) + sign
        elif m.group("int"):  # only 0 is meaningful: angles are in units of pi
            const += sign * Fraction(int(m.group("int")))
        else:
            const += sign * Fraction(int(m.group("num") or 1), int(m.group("den") or 1))
    return const, coefs


def _format_entry(const: float, coefs: NDArray[np.float64], names: Sequence[str]) -> str:
    parts: list[str] = []
    for c, name in zip(coefs, names):
        k = int(round(c))
        if k == 0:
            continue
        mag = "" if abs(k) == 1 else f"{abs(k)}"
        parts.append(("- " if k < 0 else "+ ") + mag + display_name(name))
    fr = Fraction(const).limit_denominator(12)
    fr = fr - 2 * ((fr + 1) // 2)  # into (-1, 1]: angles mod 2 pi
    if fr == -1:
        fr = Fraction(1)
    if fr != 0:
        num = "" if abs(fr.numerator) == 1 else str(abs(fr.numerator))
        den = "" if fr.denominator == 1 else f"/{fr.denominator}"
        parts.append(("- " if fr < 0 else "+ ") + f"{num}π{den}")
    if not parts:
        return "0"
    text = " ".join(parts)
    return text[2:] if text.startswith("+ ") else "-" + text[2:]


@dataclass(frozen=True, eq=False)
class SymbolicPlan:
    """A plan whose entries are linear forms in named free angles.

    Parameters
    ----------
    forms : array (m, n, 1 + S)
        ``forms[k, j, 0]`` is the constant of entry (k, j) in units of pi;
        ``forms[k, j, 1 + s]`` the coefficient of free angle ``symbols[s]``.
    symbols : tuple of str
        Names of the free angles (``alpha1``, ``beta``, ``B.delta``, ...).
        Names starting with ``alpha`` (after an optional ``block.`` prefix)
        are the free first-joint angles, one per pose group.
    ties : tuple of (str, str)
        ``(a, b)``: when fitting into joint limits, angle ``a`` is set equal
        to ``b`` (pattern 9 with ``beta2 = beta1`` needs the least joint range).
    name : str
        A label, e.g. ``"(9)"`` or ``"(7) x (9)"``.
    """

    forms: NDArray[np.float64]
    symbols: tuple[str, ...]
    ties: tuple[tuple[str, str], ...] = ()
    name: str = ""

    def __post_init__(self) -> None:
        f = np.asarray(self.forms, dtype=float)
        if f.ndim != 3 or f.shape[2] != 1 + len(self.symbols):
            raise ValueError(f"forms must be (m, n, 1 + {len(self.symbols)}); got {f.shape}")
        if len(set(self.symbols)) != len(self.symbols):
            raise ValueError(f"free angle names must be distinct; got {self.symbols}")
        object.__setattr__(self, "forms", readonly(f))
        object.__setattr__(self, "symbols", tuple(self.symbols))
        object.__setattr__(self, "ties", tuple((a, b) for a, b in self.ties
                                               if a in self.symbols and b in self.symbols))

    # -- construction ------------------------------------------------------------------
    @classmethod
    def parse(cls, rows: Sequence[Sequence[str]], name: str = "",
              ties: Sequence[tuple[str, str]] = ()) -> "SymbolicPlan":
        """Build a plan from rows of entries written as in the paper.

        Examples
        --------
        >>> p = SymbolicPlan.parse([["alpha1", "beta"], ["alpha2", "beta + pi"]], "(5)")
        >>> p.table()[1]
        ['α2', 'β + π']
        """
        parsed = [[_parse_entry(e) for e in row] for row in rows]
        symbols: list[str] = []
        for row in parsed:
            for _, coefs in row:
                symbols += [s for s in coefs if s not in symbols]
        forms = np.zeros((len(rows), len(rows[0]), 1 + len(symbols)))
        for k, row in enumerate(parsed):
            if len(row) != forms.shape[1]:
                raise ValueError(f"pattern {name}: row {k + 1} has {len(row)} entries, not {forms.shape[1]}")
            for j, (const, coefs) in enumerate(row):
                forms[k, j, 0] = float(const)
                for s, c in coefs.items():
                    forms[k, j, 1 + symbols.index(s)] = c
        return cls(forms, tuple(symbols), tuple(ties), name)

    # -- sizes ---------------------------------------------------------------------------
    @property
    def n_poses(self) -> int:
        """Number of poses m."""
        return int(self.forms.shape[0])

    @property
    def n_links(self) -> int:
        """Number of links (columns) n."""
        return int(self.forms.shape[1])

    @property
    def alphas(self) -> tuple[str, ...]:
        """The free angles of column 1 (one per pose group), in order."""
        used = np.flatnonzero(np.any(self.forms[:, 0, 1:] != 0, axis=0))
        return tuple(self.symbols[s] for s in used)

    # -- the three properties --------------------------------------------------------------
    def rename(self, mapping: Mapping[str, str] | str) -> "SymbolicPlan":
        """Rename free angles: a mapping old -> new, or a prefix (``"B"`` gives ``B.beta``)."""
        if isinstance(mapping, str):
            prefix = mapping
            mapping = {s: f"{prefix}.{s.rpartition('.')[2]}" for s in self.symbols}
        new = tuple(mapping.get(s, s) for s in self.symbols)
        ties = tuple((mapping.get(a, a), mapping.get(b, b)) for a, b in self.ties)
        return SymbolicPlan(self.forms, new, ties, self.name)

    def _widen(self, symbols: Sequence[str]) -> NDArray[np.float64]:
        out = np.zeros(self.forms.shape[:2] + (1 + len(symbols),))
        out[..., 0] = self.forms[..., 0]
        for s, name in enumerate(self.symbols):
            out[..., 1 + list(symbols).index(name)] = self.forms[..., 1 + s]
        return out

    def _pruned(self, forms: NDArray[np.float64], symbols: Sequence[str],
                ties: Sequence[tuple[str, str]], name: str) -> "SymbolicPlan":
        used = np.flatnonzero(np.any(forms[..., 1:] != 0, axis=(0, 1)))
        keep = [symbols[s] for s in used]
        return SymbolicPlan(np.concatenate([forms[..., :1], forms[..., 1 + used]], axis=2),
                            tuple(keep), tuple(ties), name)

    def compose(self, second: "SymbolicPlan") -> "SymbolicPlan":
        """Property 3 (:func:`~optdesign.patterns.properties.compose`): this chain, then ``second``.

        The free angles of ``second``'s first column (its alphas) vanish with
        the virtual joint; the other free angles of the two plans must have
        distinct names (see :meth:`rename`).
        """
        dropped = set(second.alphas)
        clash = (set(self.symbols) & set(second.symbols)) - dropped
        if clash:
            raise InvalidInputError(f"compose: free angles {sorted(clash)} appear in both plans; "
                                    "rename one plan first.")
        # The virtual joint's alphas go with its column; renamed, they cannot clash on the way.
        b = second.rename({s: f"{s}#virtual" for s in dropped})
        symbols = list(self.symbols) + list(b.symbols)
        forms = properties.compose(self._widen(symbols), b._widen(symbols))
        return self._pruned(forms, symbols, self.ties + b.ties, f"{self.name} x {second.name}")

    def permute(self, order: Sequence[int]) -> "SymbolicPlan":
        """Property 2 (:func:`~optdesign.patterns.properties.permute`)."""
        return SymbolicPlan(properties.permute(self.forms, order), self.symbols, self.ties, self.name)

    def superpose(self, *others: "SymbolicPlan") -> "SymbolicPlan":
        """Property 1 (:func:`~optdesign.patterns.properties.superpose`).

        Free angles with the same name are the same angle (superposing a plan
        with itself repeats its poses).
        """
        plans = (self,) + others
        symbols: list[str] = []
        for p in plans:
            symbols += [s for s in p.symbols if s not in symbols]
        forms = properties.superpose(*[p._widen(symbols) for p in plans])
        ties = tuple(dict.fromkeys(t for p in plans for t in p.ties))
        return SymbolicPlan(forms, tuple(symbols), ties, " + ".join(p.name for p in plans))

    # -- numbers -----------------------------------------------------------------------------
    def tie_matrix(self) -> NDArray[np.float64]:
        """(S, S) matrix T with ``coefs @ T`` = the coefficients once the ties are substituted."""
        T = np.eye(len(self.symbols))
        for a, b in self.ties:
            ia, ib = self.symbols.index(a), self.symbols.index(b)
            T[ia, ia], T[ia, ib] = 0.0, 1.0
        return T

    def evaluate(self, values: Mapping[str, float]) -> NDArray[np.float64]:
        """The numeric plan (m, n), radians, for the free angles ``values`` (radians).

        The result is not wrapped into any joint limits; see
        :func:`optdesign.patterns.rules.wrap_into_limits`.
        """
        missing = [s for s in self.symbols if s not in values]
        if missing:
            raise InvalidInputError(f"evaluate: no value for free angle(s) {', '.join(missing)} "
                                    f"of pattern {self.name}.")
        f = np.array([float(values[s]) for s in self.symbols])
        return np.pi * self.forms[..., 0] + self.forms[..., 1:] @ f

    # -- text ------------------------------------------------------------------------------------
    def table(self) -> list[list[str]]:
        """The entries as text, in the paper's notation (``δ1_B + π``)."""
        out = [[""] * self.n_links for _ in range(self.n_poses)]
        for j in range(self.n_links):
            col = self.forms[:, j, :]
            # Terms in the order they first appear down the column: "φ + δ1 - δ2", as the paper.
            first = np.where(np.any(col[:, 1:] != 0, axis=0), np.argmax(col[:, 1:] != 0, axis=0), col.shape[0])
            order = np.argsort(first, kind="stable")
            names = [self.symbols[s] for s in order]
            for k in range(self.n_poses):
                out[k][j] = _format_entry(col[k, 0], col[k, 1 + order], names)
        return out
