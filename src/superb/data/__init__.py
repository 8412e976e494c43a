"""Datasets: the :class:`Trajectories` data model (readers and generators build on it)."""

from superb.data.trajectories import Trajectories

__all__ = ["Trajectories"]
