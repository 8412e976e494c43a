"""Exact tabular SUPERB and the paper's worked examples (Figure 1, Propositions 1, 2, 2a)."""

from superb.tabular.core import (
    TabularDataset,
    TabularResult,
    empirical_top_quantile_mean,
    run_tabular_superb,
)
from superb.tabular.coverage import ChainCoverage, chain_coverage
from superb.tabular.io import read_tabular
from superb.tabular.mdps import FIGURE1_OPTIMAL_PATH, figure1_dataset, necessity_dataset

__all__ = [
    "FIGURE1_OPTIMAL_PATH",
    "ChainCoverage",
    "TabularDataset",
    "TabularResult",
    "chain_coverage",
    "empirical_top_quantile_mean",
    "figure1_dataset",
    "necessity_dataset",
    "read_tabular",
    "run_tabular_superb",
]
