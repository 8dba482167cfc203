"""Benchmark: domain fitting and free-space queries on a few workspaces.

``run() -> dict`` (JSON-ready); ``python benchmarks/bench_domains.py`` prints it.
Times are wall-clock on a possibly shared machine: compare ratios within one run.
"""

from __future__ import annotations

import json
import platform
import sys
import time
from collections import deque
from pathlib import Path

import numpy as np
import shapely

from navtool.core.domains import fit_legs
from navtool.core.free_space import FreeSpace, FreeSpace2D, FreeSpace3D
from navtool.core.superellipse import Superellipse
from navtool.core.tables import CanonicalLeg

ARENA = Path(__file__).resolve().parents[2] / "shared" / "maps" / "movingai_arena" / "arena.map"
SEED = 20261213


def _shapes(dim: int) -> list[CanonicalLeg]:
    if dim == 2:
        return [CanonicalLeg("single-integrator", 2, (1.0, b), p, (0.5, 0.0), 0.1)
                for b in (0.4, 0.7) for p in (2.0, 4.0)]
    return [CanonicalLeg("single-integrator", 3, (1.0, 0.5, 0.5), p, (0.5, 0.0, 0.0), 0.1)
            for p in (2.0, 4.0)]


def _arena():
    lines = ARENA.read_text().splitlines()
    h, w = int(lines[1].split()[1]), int(lines[2].split()[1])
    grid = np.array([list(r[:w]) for r in lines[4:4 + h]])
    blocked = np.isin(grid, list("@OTW"))
    cells = [shapely.box(x, h - 1 - y, x + 1, h - y)
             for y, x in zip(*np.nonzero(blocked), strict=True)]
    union = shapely.union_all(cells)
    polys = list(union.geoms) if hasattr(union, "geoms") else [union]
    free = FreeSpace2D(shapely.box(0, 0, w, h), [], polys, 0.2)
    last = (ARENA.parent / (ARENA.name + ".scen")).read_text().splitlines()[-1].split("\t")
    start, goal = (int(last[4]), int(last[5])), (int(last[6]), int(last[7]))

    def centre(c):
        return np.array([c[0] + 0.5, h - 1 - c[1] + 0.5])

    prev = {start: None}
    queue = deque([start])
    while queue:
        cur = queue.popleft()
        if cur == goal:
            break
        for dx in (-1, 0, 1):
            for dy in (-1, 0, 1):
                nxt = (cur[0] + dx, cur[1] + dy)
                if nxt not in prev and 0 <= nxt[0] < w and 0 <= nxt[1] < h and \
                        free.segment_free(centre(cur), centre(nxt)):
                    prev[nxt] = cur
                    queue.append(nxt)
    cells_path = [goal]
    while prev[cells_path[-1]] is not None:
        cells_path.append(prev[cells_path[-1]])
    pts = [centre(c) for c in reversed(cells_path)]
    out, i = [pts[0]], 0
    while i < len(pts) - 1:
        j = len(pts) - 1
        while j > i + 1 and not free.segment_free(pts[i], pts[j]):
            j -= 1
        out.append(pts[j])
        i = j
    return free, np.array(out), 0.2, 0.25


def _workspaces(rng: np.random.Generator):
    box = shapely.box(0, 0, 10, 10)
    line = np.array([[1.0, 5.0], [9.0, 5.0]])
    yield "open-2d", FreeSpace2D(box, [], [], 0.1), line, 0.1, 0.2
    disks = []
    while len(disks) < 12:
        c = rng.uniform(0.5, 9.5, 2)
        r = float(rng.uniform(0.2, 0.6))
        if abs(c[1] - 5.0) > r + 0.35:
            disks.append((tuple(c), r))
    yield "clutter-2d", FreeSpace2D(box, disks, [], 0.1), line, 0.1, 0.2
    yield ("arena-map", *_arena())
    free3 = FreeSpace3D((0, 0, 0), (10, 10, 10), [((5, 5, 5), 1.5)],
                        [((2, 6, 0), (3, 7, 8))], 0.2)
    yield ("spheres-3d", free3, np.array([[1.0, 1, 1], [8, 2, 8], [9, 9, 9]]), 0.1, 0.3)


def _count_checks(free: FreeSpace):
    counter = {"n": 0}
    original = free.scale_limit

    def counted(*a, **k):
        counter["n"] += 1
        return original(*a, **k)

    free.scale_limit = counted
    return counter


def run() -> dict:
    """Time fitting, containment checks and point queries; JSON-ready results."""
    rng = np.random.default_rng(SEED)
    results = []
    for name, free, path, r0, rn in _workspaces(rng):
        counter = _count_checks(free)
        t0 = time.perf_counter()
        legs, _ = fit_legs(free, path, path[0], path[-1], r0, rn, _shapes(free.dim))
        fit_s = time.perf_counter() - t0
        fitted_checks = counter["n"]
        # isolated containment checks on the fitted domains (exact, through the centre)
        t0 = time.perf_counter()
        reps = 0
        while time.perf_counter() - t0 < 0.5:
            for leg in legs:
                assert free.contains_domain(leg.domain)
                reps += 1
        contain_rate = reps / (time.perf_counter() - t0)
        lo, hi = free.bounding_box()
        pts = rng.uniform(lo, hi, size=(100_000, free.dim))
        t0 = time.perf_counter()
        free.is_free(pts)
        vec_rate = len(pts) / (time.perf_counter() - t0)
        if free.dim == 2:
            fn = free.point_checker()
            pl = pts[:50_000].tolist()
            t0 = time.perf_counter()
            for x, y in pl:
                fn(x, y)
            point_rate = len(pl) / (time.perf_counter() - t0)
        else:
            fn = free.is_free_point
            pl = pts[:20_000].tolist()
            t0 = time.perf_counter()
            for q in pl:
                fn(*q)
            point_rate = len(pl) / (time.perf_counter() - t0)
        results.append({
            "workspace": name,
            "dim": free.dim,
            "legs": len(legs),
            "fit_seconds": round(fit_s, 4),
            "scale_limit_calls_in_fit": fitted_checks,
            "scale_limit_calls_per_s_in_fit": round(fitted_checks / fit_s, 1),
            "contains_domain_per_s": round(contain_rate, 1),
            "is_free_vectorised_points_per_s": round(vec_rate),
            "is_free_single_point_per_s": round(point_rate),
        })
    # the cost of exactness: one exact check vs a 256-point polygon test of ∂D
    free = FreeSpace2D(shapely.box(0, 0, 10, 10), [((5.0, 7.5), 1.0)],
                       [shapely.box(7, 1, 8, 3)], 0.1)
    dom = Superellipse.make((4.0, 4.0), (2.0, 0.9), 4.0, angle=0.3)
    t0 = time.perf_counter()
    for _ in range(200):
        free.contains_domain(dom)
    exact_s = (time.perf_counter() - t0) / 200
    t0 = time.perf_counter()
    for _ in range(200):
        bool(np.all(free.is_free(dom.boundary(256))))
    sampled_s = (time.perf_counter() - t0) / 200
    return {
        "benchmark": "domains",
        "seed": SEED,
        "python": sys.version.split()[0],
        "machine": platform.machine(),
        "workspaces": results,
        "exact_vs_sampled_check_seconds": {"exact": exact_s, "sampled_256": sampled_s},
    }


if __name__ == "__main__":
    print(json.dumps(run(), indent=2))


def summary(result: dict) -> list[tuple[str, object]]:
    """README rows: legs and fitting time per workspace, containment checks per second."""
    rows = []
    for w in result["workspaces"]:
        rows.append((f"fit {w['workspace']}: legs / seconds / contains_domain per s",
                     f"{w['legs']} / {w['fit_seconds']:.2f} / {w['contains_domain_per_s']:.0f}"))
    ex = result["exact_vs_sampled_check_seconds"]
    rows.append(("exact containment check vs 256-point sampled [s]",
                 f"{ex['exact']:.2e} vs {ex['sampled_256']:.2e}"))
    return rows
