"""The columns of a results table: which agent, on which labels, with which targets.

A column is parsed once from its key (``"bc"``, ``"sb2"``, ``"sb2-keep-original"``) into a
:class:`Column`, and everything else (display name, order, seed, what it trains on) is read
from its fields. Methods (``--methods``) expand into columns: ``superb`` gives one ``sbN`` per
requested iteration count, and each Table-2 ablation of the paper is a method of its own:

``superb-keep-original``
    the policy trains on the SUPERB labels *and* the Monte-Carlo labels (every step twice);
``superb-static``
    a static target (the largest label, decremented by each reward) instead of the dynamic one;
``superb-undiscounted``
    no reward transform and no discount (gamma 1, the paper's end-of-episode rule): its own
    SUPERB run on the dataset's stored rewards.

``--iterations auto`` adds the column ``sb-auto``, SB(auto): the run's offline stopping rule
(:mod:`superb.core.stopping`) picks the number of iterations N per seed, and SB(auto) is then
exactly SB(N), the same policy with the same seed (one training serves both when SB(N) is
also requested).
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from superb.errors import SuperbError

__all__ = ["AUTO_KEY", "MAX_ITERATIONS", "METHODS", "VARIANTS", "Column", "expand_methods"]

MAX_ITERATIONS = 99  # seed indices: 10 + n + a variant's offset (100, 200, 300) stay distinct

# kind -> (display name, table position, seed index); SB(n) sits between RvS and IQL.
_KINDS: dict[str, tuple[str, int, int]] = {
    "bc": ("BC", 0, 0),
    "pbc": ("%BC", 1, 1),
    "rvs": ("RvS", 2, 2),
    "sb": ("SB", 3, 10),
    "auto": ("SB(auto)", 3, 10),
    "iql": ("IQL", 99, 3),
}
AUTO_KEY = "sb-auto"
_AUTO_ORDER = MAX_ITERATIONS + 1  # SB(auto) after SB(1..N)
# variant -> (display suffix, seed offset); "" is SUPERB as the paper runs it.
VARIANTS: dict[str, tuple[str, int]] = {
    "": ("", 0),
    "keep-original": (" keep-orig", 100),
    "static": (" static", 200),
    "undiscounted": (" undisc.", 300),
}
METHODS: tuple[str, ...] = (
    "bc",
    "pbc",
    "rvs",
    "superb",
    *(f"superb-{v}" for v in VARIANTS if v),
    "iql",
)


@dataclass(frozen=True)
class Column:
    """One column: ``kind`` (bc, pbc, rvs, sb, auto, iql), SUPERB iterations ``n`` (sb only)
    and a Table-2 ``variant`` of SUPERB (``""``: none). ``auto`` is SB(auto): its ``n`` is the
    most iterations its stopping rule may choose, and each seed trains ``Column("sb", N)``."""

    kind: str
    n: int = 0
    variant: str = ""

    def __post_init__(self) -> None:
        if self.kind not in _KINDS:
            raise SuperbError(f"unknown column kind '{self.kind}'")
        if self.variant not in VARIANTS or (self.variant and self.kind != "sb"):
            raise SuperbError(f"unknown column variant '{self.variant}' for '{self.kind}'")
        if (self.kind in ("sb", "auto")) != (1 <= self.n <= MAX_ITERATIONS):
            raise SuperbError(
                f"column '{self.kind}' with {self.n} iterations (SUPERB: 1..{MAX_ITERATIONS})"
            )

    @classmethod
    def parse(cls, key: str) -> Column:
        """``"sb2-keep-original"`` -> ``Column("sb", 2, "keep-original")``."""
        if key == AUTO_KEY:  # the bound is the run's, not the key's: results name it
            return cls("auto", MAX_ITERATIONS)
        match = re.fullmatch(r"sb([1-9][0-9]?)(?:-([a-z-]+))?|([a-z]+)", key)
        if match is None:
            raise SuperbError(f"unknown column '{key}'")
        if match.group(3):
            if match.group(3) == "auto":
                raise SuperbError(f"unknown column '{key}' (SB(auto) is '{AUTO_KEY}')")
            return cls(match.group(3))
        return cls("sb", int(match.group(1)), match.group(2) or "")

    @property
    def key(self) -> str:
        """The column's id in files and results: ``bc``, ``sb2``, ``sb2-keep-original``."""
        if self.kind == "auto":
            return AUTO_KEY
        if self.kind != "sb":
            return self.kind
        return f"sb{self.n}" + (f"-{self.variant}" if self.variant else "")

    @property
    def name(self) -> str:
        """The table heading: ``BC``, ``%BC``, ``SB(2)``, ``SB(2) keep-orig``."""
        label = _KINDS[self.kind][0]
        if self.kind != "sb":
            return label
        return f"SB({self.n}){VARIANTS[self.variant][0]}"

    @property
    def order(self) -> tuple[int, int, int]:
        """Table order: BC, %BC, RvS, SB(1..N), each variant's SB(1..N), IQL."""
        n = _AUTO_ORDER if self.kind == "auto" else self.n
        return (_KINDS[self.kind][1], VARIANTS[self.variant][1], n)

    @property
    def seed_index(self) -> int:
        """The column's part of its stage seeds (unchanged by the layout: bc 0 ... sbN 10+N)."""
        return _KINDS[self.kind][2] + self.n + VARIANTS[self.variant][1]

    @property
    def conditioned(self) -> bool:
        """Whether the policy reads a return label (BC and %BC do not)."""
        return self.kind in ("rvs", "sb", "auto")

    @property
    def label_source(self) -> str:
        """Which SUPERB run its labels come from: ``""`` (the run's labels) or
        ``"undiscounted"`` (its own run without reward transform and discount)."""
        return "undiscounted" if self.variant == "undiscounted" else ""

    @property
    def label_iteration(self) -> int:
        """Which iteration's labels (and return model) it uses: 0 for RvS, n for SB(n); for
        SB(auto) the most it may use (the labels must go that far)."""
        return self.n


def expand_methods(
    methods: tuple[str, ...], iterations: tuple[int, ...], auto_iterations: int = 0
) -> list[Column]:
    """The columns of ``--methods`` and ``--iterations``, in table order; ``auto_iterations``
    (> 0) adds SB(auto) with that bound to the method ``superb``."""
    unknown = sorted(set(methods) - set(METHODS))
    if unknown:
        raise SuperbError(f"unknown method '{unknown[0]}' (choose from {', '.join(METHODS)})")
    out: list[Column] = []
    for method in methods:
        if method.startswith("superb"):
            variant = method[len("superb-") :] if method != "superb" else ""
            out += [Column("sb", n, variant) for n in sorted(set(iterations))]
            if method == "superb" and auto_iterations:
                out.append(Column("auto", auto_iterations))
        else:
            out.append(Column(method))
    return sorted(set(out), key=lambda c: c.order)
