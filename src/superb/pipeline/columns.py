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

The rest of Table 1, and DT on SUPERB's labels (new here):

``dt``
    Decision Transformer (:mod:`superb.agents.dt`) on the Monte-Carlo labels, conditioned at
    evaluation by the same target rule as RvS;
``dt-superb`` (or one column, ``dt-sbN``)
    the same DT trained on SB(N)'s labels, with SB(N)'s targets;
``rvsr``
    RvS-R as Emmons et al. publish it: average reward-to-go labels, raw inputs, a constant
    target (:func:`superb.core.returns.average_reward_to_go`);
``cql``
    Conservative Q-Learning (:mod:`superb.agents.cql`), beside IQL.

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

# kind -> (display name, table position, seed index); Table 1's RvS-family columns in its
# order (BC, %BC, DT, RvS-R, RvS, SB(n)), then DT on SUPERB's labels, then CQL and IQL.
# The seed indices of the first kinds never change (a run's seeds stay what they were).
_KINDS: dict[str, tuple[str, int, int]] = {
    "bc": ("BC", 0, 0),
    "pbc": ("%BC", 1, 1),
    "dt": ("DT", 2, 5),
    "rvsr": ("RvS-R", 3, 6),
    "rvs": ("RvS", 4, 2),
    "sb": ("SB", 5, 10),
    "auto": ("SB(auto)", 5, 10),
    "dtsb": ("DT-SB", 6, 500),
    "cql": ("CQL", 98, 4),
    "iql": ("IQL", 99, 3),
}
_ITERATED = ("sb", "auto", "dtsb")  # the kinds with a number of SUPERB iterations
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
    "dt",
    "rvsr",
    "rvs",
    "superb",
    *(f"superb-{v}" for v in VARIANTS if v),
    "dt-superb",
    "cql",
    "iql",
)
_DT_SB = re.compile(r"dt-sb([1-9][0-9]?)")  # one DT-on-SUPERB column, e.g. dt-sb2


@dataclass(frozen=True)
class Column:
    """One column: ``kind`` (bc, pbc, dt, rvsr, rvs, sb, auto, dtsb, cql, iql), SUPERB
    iterations ``n`` (sb, auto and dtsb only) and a Table-2 ``variant`` of SUPERB (``""``:
    none). ``auto`` is SB(auto): its ``n`` is the most iterations its stopping rule may choose,
    and each seed trains ``Column("sb", N)``. ``dtsb`` is DT trained on SB(n)'s labels."""

    kind: str
    n: int = 0
    variant: str = ""

    def __post_init__(self) -> None:
        if self.kind not in _KINDS:
            raise SuperbError(f"unknown column kind '{self.kind}'")
        if self.variant not in VARIANTS or (self.variant and self.kind != "sb"):
            raise SuperbError(f"unknown column variant '{self.variant}' for '{self.kind}'")
        if (self.kind in _ITERATED) != (1 <= self.n <= MAX_ITERATIONS):
            raise SuperbError(
                f"column '{self.kind}' with {self.n} iterations (SUPERB: 1..{MAX_ITERATIONS})"
            )

    @classmethod
    def parse(cls, key: str) -> Column:
        """``"sb2-keep-original"`` -> ``Column("sb", 2, "keep-original")``."""
        if key == AUTO_KEY:  # the bound is the run's, not the key's: results name it
            return cls("auto", MAX_ITERATIONS)
        if dt_sb := _DT_SB.fullmatch(key):
            return cls("dtsb", int(dt_sb.group(1)))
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
        if self.kind == "dtsb":
            return f"dt-sb{self.n}"
        if self.kind != "sb":
            return self.kind
        return f"sb{self.n}" + (f"-{self.variant}" if self.variant else "")

    @property
    def name(self) -> str:
        """The table heading: ``BC``, ``%BC``, ``SB(2)``, ``SB(2) keep-orig``."""
        label = _KINDS[self.kind][0]
        if self.kind == "dtsb":
            return f"DT-SB({self.n})"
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
        """Whether the policy reads a return label (BC, %BC, CQL and IQL do not)."""
        return self.kind in ("dt", "rvsr", "rvs", "sb", "auto", "dtsb")

    @property
    def needs_superb(self) -> bool:
        """Whether it uses a SUPERB run's labels or return model (RvS-R has its own labels)."""
        return self.conditioned and self.kind != "rvsr"

    @property
    def label_source(self) -> str:
        """Which SUPERB run its labels come from: ``""`` (the run's labels) or
        ``"undiscounted"`` (its own run without reward transform and discount)."""
        return "undiscounted" if self.variant == "undiscounted" else ""

    @property
    def label_iteration(self) -> int:
        """Which iteration's labels (and return model) it uses: 0 for RvS and DT, n for SB(n)
        and DT-SB(n); for SB(auto) the most it may use (the labels must go that far)."""
        return self.n


def expand_methods(
    methods: tuple[str, ...], iterations: tuple[int, ...], auto_iterations: int = 0
) -> list[Column]:
    """The columns of ``--methods`` and ``--iterations``, in table order; ``auto_iterations``
    (> 0) adds SB(auto) with that bound to the method ``superb``."""
    unknown = sorted(m for m in set(methods) - set(METHODS) if not _DT_SB.fullmatch(m))
    if unknown:
        raise SuperbError(f"unknown method '{unknown[0]}' (choose from {', '.join(METHODS)})")
    out: list[Column] = []
    for method in methods:
        if method == "dt-superb":
            out += [Column("dtsb", n) for n in sorted(set(iterations))]
        elif dt_sb := _DT_SB.fullmatch(method):
            out.append(Column("dtsb", int(dt_sb.group(1))))
        elif method.startswith("superb"):
            variant = method[len("superb-") :] if method != "superb" else ""
            out += [Column("sb", n, variant) for n in sorted(set(iterations))]
            if method == "superb" and auto_iterations:
                out.append(Column("auto", auto_iterations))
        else:
            out.append(Column(method))
    return sorted(set(out), key=lambda c: c.order)
