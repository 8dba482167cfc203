"""Documented limits on what navtool reads, checked up front (docs/hostile-input.md).

Two kinds:

* **Budgets** of the planning work — explicit obstacles, map cells, the workspace's
  extent over its clearance, and an estimate of the memory a plan needs. They are
  checked when a mission and its map are read, before anything is computed; beyond
  one, the mission is refused with one line naming the limit and the ``navtool plan``
  flag that raises it (:class:`Limits`, built from the flags). The defaults are the
  named constants below, chosen from measurements on the project's 2-core machine.
* **Format limits** that hold for every file: bytes per file kind, digits of an
  integer, levels of nesting, the size of a coordinate, the physical ranges of the
  vehicle's parameters, the nodes of a table. They are not budgets but sanity bounds
  (nothing legitimate comes near them) and are not overridable.

Every violation raises :class:`navtool.errors.LimitError` (an ``InputError``: exit 1).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from navtool.errors import LimitError

__all__ = [
    "MAX_OBSTACLES",
    "MAX_MAP_CELLS",
    "MAX_EXTENT_RATIO",
    "MAX_MEMORY_BYTES",
    "MEMORY_BASE_BYTES",
    "BYTES_PER_ROUND_OBSTACLE",
    "BYTES_PER_EDGE",
    "BYTES_PER_MAP_CELL",
    "MAX_INT_DIGITS",
    "MAX_NESTING",
    "MAX_ABS_COORDINATE",
    "MAX_FILE_BYTES",
    "MAX_TABLE_NODES",
    "MAX_TABLE_META_BYTES",
    "MAX_LEGS",
    "MAX_SEED",
    "MAX_PLANNER_ITERATIONS",
    "SIGMA_RANGE",
    "SPEED_RANGE",
    "INPUT_BOUND_RANGE",
    "CONTROL_RATE_RANGE",
    "DT_RANGE",
    "MAX_STEPS_PER_LEG",
    "Limits",
    "check_range",
    "check_simulation_step",
    "memory_estimate",
]

# -- budgets (overridable by `navtool plan` flags) -------------------------------------
#: Explicit obstacles in a mission file (``--max-obstacles``). 10,000 circles plan;
#: the exact distance test (core/free_space.py) keeps one array of 4096 points × obstacles.
MAX_OBSTACLES = 20_000
#: Cells of an occupancy-grid map, rows × columns (``--max-map-cells``): 2000 × 2000.
MAX_MAP_CELLS = 4_000_000
#: Largest workspace extent over its smallest length scale — the clearance c, or the
#: goal or start radius if smaller (``--max-extent-ratio``). OMPL's motion check samples
#: a segment every min(c/2, extent/400) (navtool.io.ompl_planner), so its work grows
#: with extent/c, and legs shrink to the goal radius near the goal: 4000 is 400 m of
#: workspace at 0.1 m. (Shipped missions: 40–175.)
MAX_EXTENT_RATIO = 4_000.0
#: Memory a plan may need by :func:`memory_estimate` (``--max-memory``, bytes).
MAX_MEMORY_BYTES = 4 * 2**30

#: Memory model of the planner (measured on the project's machine, Python 3.11):
#: peak RSS of ``navtool plan missions/two_disks.toml`` (imports included), 212 MB;
MEMORY_BASE_BYTES = 250_000_000
#: numpy temporaries per disk/ball of FreeSpace2D.distance_to_obstacles (197 kB
#: measured; 10,000 circles → 2.25 GB estimated, 2.4 GB observed in issue 11);
BYTES_PER_ROUND_OBSTACLE = 200_000
#: per straight edge of an obstacle outline (shapely lines, STRtree, union, prepared
#: geometry: 3.1–4.0 kB measured on checkerboard maps of 150² and 250² cells);
BYTES_PER_EDGE = 4_000
#: per map cell (the int8 map, its masks and the free-space raster).
BYTES_PER_MAP_CELL = 16

# -- format limits (fixed) -------------------------------------------------------------
#: Digits of any integer in a TOML, JSON or YAML file (2**64 has 20).
MAX_INT_DIGITS = 30
#: Levels of nesting of lists and tables/objects in any file.
MAX_NESTING = 64
#: Largest |coordinate| in world units (metres): float64 keeps 1e-7 m of resolution.
MAX_ABS_COORDINATE = 1e9
#: Largest file of each kind, in bytes (read with this cap: `/dev/zero` cannot exhaust
#: memory). Maps are also bounded by their cells (:data:`MAX_MAP_CELLS`).
MAX_FILE_BYTES = {
    "mission": 64 * 2**20,
    "plan": 64 * 2**20,
    "certificate": 64 * 2**20,
    "catalog": 16 * 2**20,
    "tablespec": 2**20,
    "map YAML": 2**20,
    "scenario": 64 * 2**20,
    "points": 64 * 2**20,
    "table": 512 * 2**20,
}
#: Nodes of a table grid (float32 g plus its control field: ≤ 256 MiB in 3-D).
MAX_TABLE_NODES = 16 * 2**20
#: Bytes of a table's JSON metadata.
MAX_TABLE_META_BYTES = 2**20
#: Legs of a plan.
MAX_LEGS = 100_000
#: Planner seeds are 1 … 2**32 − 1 (OMPL's RNG seed is a 32-bit unsigned integer).
MAX_SEED = 2**32 - 1
#: Planner iteration budget.
MAX_PLANNER_ITERATIONS = 100_000_000
#: Physical ranges, inclusive (SI units): noise σ [m/√s, car: rad/√s], car speed [m/s],
#: input bound [m/s or rad/s], control rate [Hz], Euler–Maruyama step [s].
SIGMA_RANGE = (1e-9, 1e6)
SPEED_RANGE = (1e-9, 1e6)
INPUT_BOUND_RANGE = (1e-9, 1e9)
CONTROL_RATE_RANGE = (1e-3, 1e4)
DT_RANGE = (1e-6, 10.0)
#: Most Euler–Maruyama steps from a leg's start to its time cap (two_disks: 1.2e8).
MAX_STEPS_PER_LEG = 1e10


def check_range(value: float, bounds: tuple[float, float], *, file: str | None,
                field: str) -> float:
    """``value`` if it lies in ``bounds`` (inclusive), else a LimitError naming the field."""
    lo, hi = bounds
    if not (math.isfinite(value) and lo <= value <= hi):
        raise LimitError(f"expected a number from {lo:g} to {hi:g}, got {value:.6g}",
                         file=file, field=field)
    return float(value)


def check_simulation_step(dt: float, time_caps: list[float], *, file: str | None) -> None:
    """Refuse a simulation that could not finish: a tiny step or too many steps per leg.

    Parameters
    ----------
    dt
        The Euler–Maruyama step [s] (``--dt`` or the plan's default).
    time_caps
        Each leg's time cap [s] (a path that reaches it is a timeout).

    A step below :data:`DT_RANGE` comes from a plan's very fast control rate or very
    large input bound; more than :data:`MAX_STEPS_PER_LEG` steps to a leg's cap from very
    low noise (the optimal law is lazy: its time scale is ℓ²/σ²). Either would run for
    hours; the caller gets one line instead.
    """
    lo, _hi = DT_RANGE
    if not (math.isfinite(dt) and lo <= dt):
        raise LimitError(f"the simulation step would be {dt:.3g} s, below the minimum of "
                         f"{lo:g} s (a very fast control rate or a very large input bound "
                         "for the plan's legs); pass a larger --dt", file=file)
    worst = max(time_caps, default=0.0) / dt
    if not worst <= MAX_STEPS_PER_LEG:
        raise LimitError(f"a path could need {worst:.3g} steps on one leg (time cap "
                         f"{max(time_caps):.3g} s at step {dt:.3g} s), more than the limit "
                         f"of {MAX_STEPS_PER_LEG:.0e} (very low noise for the legs' size)",
                         file=file)


def memory_estimate(*, round_obstacles: int = 0, edges: int = 0, map_cells: int = 0) -> int:
    r"""Bytes a plan is expected to need (the model of the constants above).

    .. math:: M = M_0 + n_\circ B_\circ + n_e B_e + n_c B_c

    with n∘ the disks/balls, n_e the straight edges of obstacle outlines (a box 4 in
    2-D, 12 in 3-D; a polygon its vertices; a map 4 per run of blocked cells in a row,
    an upper bound of its rectangles' edges) and n_c the map cells.
    """
    return int(MEMORY_BASE_BYTES + round_obstacles * BYTES_PER_ROUND_OBSTACLE
               + edges * BYTES_PER_EDGE + map_cells * BYTES_PER_MAP_CELL)


@dataclass(frozen=True)
class Limits:
    """The planning budgets in force (defaults: the module's constants).

    Each attribute is the largest value allowed; ``navtool plan`` sets them from
    ``--max-obstacles``, ``--max-map-cells``, ``--max-extent-ratio`` and
    ``--max-memory``.
    """

    max_obstacles: int = MAX_OBSTACLES
    max_map_cells: int = MAX_MAP_CELLS
    max_extent_ratio: float = MAX_EXTENT_RATIO
    max_memory_bytes: int = MAX_MEMORY_BYTES

    def check_obstacles(self, count: int, *, file: str, field: str) -> None:
        """Refuse more explicit obstacles than :attr:`max_obstacles`."""
        if count > self.max_obstacles:
            raise LimitError(f"{count:,} obstacles exceed the limit of "
                             f"{self.max_obstacles:,} (raise it with --max-obstacles N)",
                             file=file, field=field)

    def check_map_cells(self, rows: int, cols: int, *, file: str, field: str) -> None:
        """Refuse a map of more cells than :attr:`max_map_cells` (before reading pixels)."""
        if rows * cols > self.max_map_cells:
            raise LimitError(f"a {cols:,} × {rows:,} map has {rows * cols:,} cells, more "
                             f"than the limit of {self.max_map_cells:,} (raise it with "
                             "--max-map-cells N)", file=file, field=field)

    def check_extent(self, extent: float, scales: dict[str, float], *, file: str,
                     field: str) -> None:
        """Refuse a workspace whose extent over its smallest length scale is too large.

        ``scales`` maps names (``"clearance"``, ``"goal_radius"``, …) to lengths; the
        smallest positive one is used.
        """
        positive = {k: v for k, v in scales.items() if v > 0}
        if not positive:
            return
        name, scale = min(positive.items(), key=lambda kv: kv[1])
        ratio = extent / scale
        if ratio > self.max_extent_ratio:
            raise LimitError(f"the workspace is {extent:.6g} across at {name} {scale:g}: a "
                             f"ratio of {ratio:,.0f}, more than the limit of "
                             f"{self.max_extent_ratio:,.0f} (raise it with "
                             f"--max-extent-ratio R, or use a larger {name})",
                             file=file, field=field)

    def check_memory(self, estimate: int, *, file: str, field: str | None = None) -> None:
        """Refuse a mission whose memory estimate exceeds :attr:`max_memory_bytes`."""
        if estimate > self.max_memory_bytes:
            raise LimitError(f"planning would need about {estimate / 2**30:.1f} GiB, more "
                             f"than the limit of {self.max_memory_bytes / 2**30:.1f} GiB "
                             "(raise it with --max-memory BYTES)", file=file, field=field)
