"""What ``superb run`` runs: the dataset, the columns, the seeds and the evaluation sizes."""

from __future__ import annotations

from dataclasses import dataclass

from superb.common.checks import is_int
from superb.errors import SuperbError
from superb.pipeline.columns import Column, expand_methods

__all__ = ["RunPlan"]


@dataclass(frozen=True)
class RunPlan:
    """What to run (the config says how)."""

    dataset: str
    methods: tuple[str, ...] = ("bc", "rvs", "superb")
    iterations: tuple[int, ...] = (1, 2, 3)
    # the most iterations the SB(auto) column may choose (--iterations auto[:M]); 0: no SB(auto)
    auto_iterations: int = 0
    seeds: tuple[int, ...] = (0,)
    data_seed: int = 0
    data_size: int | None = None  # transitions of a generated dataset; None: its default
    eval_episodes: int = 100
    eval_every: int = 0  # policy epochs between evaluations; 0: only after training
    pbc_fraction: float = 0.1

    def __post_init__(self) -> None:
        if not self.methods:
            raise SuperbError("choose at least one method")
        uses_superb = any(m.startswith("superb") for m in self.methods)
        if not is_int(self.auto_iterations) or not 0 <= self.auto_iterations <= 99:
            raise SuperbError(f"--iterations auto:M needs M in 1..99, got {self.auto_iterations}")
        if uses_superb and (
            (not self.iterations and not self.auto_iterations)
            or (self.iterations and (min(self.iterations) < 1 or max(self.iterations) > 99))
        ):
            raise SuperbError(
                f"--iterations must be counts in 1..99 and/or auto, e.g. 1,2,3 or auto, "
                f"got {self.iterations}"
            )
        expand_methods(self.methods, self.iterations, self.auto_iterations)  # unknown methods
        if not self.seeds:
            raise SuperbError("choose at least one seed")
        if not all(is_int(s) and s >= 0 for s in self.seeds):
            raise SuperbError(f"seeds must be integers >= 0, got {self.seeds}")
        if not is_int(self.data_seed) or self.data_seed < 0:
            raise SuperbError(f"--data-seed must be an integer >= 0, got {self.data_seed}")
        if self.data_size is not None and (not is_int(self.data_size) or self.data_size < 1):
            raise SuperbError(f"--data-size must be a positive integer, got {self.data_size}")
        if not is_int(self.eval_episodes) or self.eval_episodes < 1:
            raise SuperbError(f"--episodes must be an integer >= 1, got {self.eval_episodes}")
        if not is_int(self.eval_every) or self.eval_every < 0:
            raise SuperbError(
                f"--eval-every must be an integer >= 0 (0: only after training), "
                f"got {self.eval_every}"
            )
        if not 0 < self.pbc_fraction <= 1:
            raise SuperbError(f"pbc_fraction must be in (0, 1], got {self.pbc_fraction}")

    @property
    def columns(self) -> list[Column]:
        """Every column of the table, in table order."""
        return expand_methods(self.methods, self.iterations, self.auto_iterations)
