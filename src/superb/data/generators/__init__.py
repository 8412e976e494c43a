"""Generators for locally made datasets: raw arrays, deterministic in a seed, no file I/O.

Each generator runs a published data procedure in the real simulator and returns a dict of
numpy arrays in the raw layout of the procedure's own files (caching, file formats and the
dataset registry are built on top of these):

- :func:`generate_pointmaze`: OGBench's pointmaze ``stitch``/``navigate`` procedure in
  ``pointmaze-{medium,large,giant}-v0`` (OGBench ``.npz`` layout).
- :func:`generate_maze2d`: D4RL's maze2d waypoint-controller procedure in Gymnasium-Robotics'
  ``PointMaze_{UMaze,Medium,Large}-v3`` (D4RL HDF5 layout).
- :func:`generate_locomotion_random`: a uniform random policy in ``{Hopper,HalfCheetah,
  Walker2d}-v5`` (D4RL HDF5 layout).

The grid helpers (:func:`maze_cells`, :func:`bfs_distances`, :func:`subgoal_cells`) are pure and
give, e.g., true shortest-path distances for diagnostics.
"""

from superb.data.generators.locomotion import generate_locomotion_random
from superb.data.generators.maze2d import generate_maze2d, maze2d_goal_xy
from superb.data.generators.pointmaze import (
    OracleSubgoal,
    bfs_distances,
    generate_pointmaze,
    maze_cells,
    subgoal_cells,
)

__all__ = [
    "OracleSubgoal",
    "bfs_distances",
    "generate_locomotion_random",
    "generate_maze2d",
    "generate_pointmaze",
    "maze2d_goal_xy",
    "maze_cells",
    "subgoal_cells",
]
