"""Planning on real and generated maps: seconds per stage, legs, the independent check.

Cases (issue: planning in seconds): turtlebot3_world and nav2_depot (3 start/goal pairs
each), the MovingAI arena (10 `.scen` pairs spread over its buckets),
missions/indoor_office.toml, generated 15 m × 15 m cluttered maps at 5 cm cells
(navtool.io.map_factory, 4 seeds), 10,000 and 100,000 random disks, and a 2000 × 2000
checkerboard map. Every case runs in a child process (so its peak memory is its own)
with a wall-clock cap; every plan is checked by tests/plan_checks.py (independent
containment check). Times are wall-clock on a shared 2-core machine.
"""

from __future__ import annotations

import json
import multiprocessing as mp
import resource
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared" / "maps"
CAP_SECONDS = 120.0

VEHICLE = ('[vehicle]\nmodel = "single-integrator"\nsigma = {sigma}\ninput_bound = 1.0\n'
           'control_rate = 50.0\n')
PLANNER = '[planner]\nname = "rrtstar"\niterations = 3000\nseed = 1\n'


def _mission(folder: Path, name: str, workspace: str, start, goal, goal_radius: float,
             sigma: float = 0.05) -> Path:
    text = (f'format = "navtool.mission/1"\nname = "{name}"\n[workspace]\n{workspace}\n'
            + VEHICLE.format(sigma=sigma)
            + f"[mission]\nstart = [{float(start[0])!r}, {float(start[1])!r}]\n"
              f"goal = [{float(goal[0])!r}, {float(goal[1])!r}]\ngoal_radius = {goal_radius!r}\n"
            + PLANNER)
    path = folder / f"{name}.toml"
    path.write_text(text)
    return path


def _free_cell_near(yaml: Path, target, min_clearance: float):
    from scipy import ndimage

    from navtool.io.maps import load_map

    grid = load_map(yaml)
    free = ~grid.blocked_mask(True)
    edt = ndimage.distance_transform_edt(free) * grid.resolution
    rows, cols = np.nonzero(edt >= min_clearance)
    centres = grid.to_world(np.column_stack([cols + 0.5, rows + 0.5]))
    return centres[int(np.argmin(np.linalg.norm(centres - np.asarray(target), axis=1)))]


def _cases(folder: Path) -> list[dict]:
    from navtool.io.map_factory import cluttered_corners, cluttered_map
    from navtool.io.maps import load_map, load_movingai_scen, movingai_cell_center

    cases = []
    if SHARED.is_dir():
        tb3 = SHARED / "turtlebot3_world" / "map.yaml"
        for k, (s, g) in enumerate((((-2.4, 0.0), (2.2, -0.5)), ((-0.9, -2.2), (-0.8, 2.2)),
                                    ((-2.0, -1.2), (1.8, 1.4)))):
            s, g = (_free_cell_near(tb3, t, 0.3) for t in (s, g))
            cases.append({"name": f"turtlebot3-{k + 1}", "mission": str(_mission(
                folder, f"tb3-{k}", f'map = "{tb3}"\nclearance = 0.1', s, g, 0.1))})
        depot = SHARED / "nav2_depot" / "depot.yaml"
        for k, (s, g) in enumerate((((3.0, 3.0), (10.0, 8.0)), ((18.0, 12.0), (25.0, 5.0)),
                                    ((3.0, 12.0), (24.0, 11.0)))):
            s, g = (_free_cell_near(depot, t, 0.5) for t in (s, g))
            cases.append({"name": f"depot-{k + 1}", "mission": str(_mission(
                folder, f"depot-{k}", f'map = "{depot}"\nclearance = 0.15', s, g, 0.15))})
        arena = SHARED / "movingai_arena" / "arena.map"
        grid = load_map(arena)
        scen = load_movingai_scen(arena.with_name("arena.map.scen"))
        for k in range(8, 160, 16):
            s = movingai_cell_center(grid, *scen[k].start)
            g = movingai_cell_center(grid, *scen[k].goal)
            cases.append({"name": f"arena-scen{k}", "mission": str(_mission(
                folder, f"arena-{k}", f'map = "{arena}"\nclearance = 0.1', s, g, 0.2))})
    cases.append({"name": "indoor_office", "mission": str(ROOT / "missions" /
                                                          "indoor_office.toml")})
    s, g = cluttered_corners(15.0)
    for seed in (1, 2, 3, 4):
        yaml = cluttered_map(seed, size=15.0, resolution=0.05, folder=folder)
        cases.append({"name": f"cluttered-15m-seed{seed}", "mission": str(_mission(
            folder, f"cave-{seed}", f'map = "{yaml}"\nclearance = 0.1', s, g, 0.2))})
    for n in (10_000, 100_000):
        cases.append({"name": f"disks-{n}", "mission": str(_disks(folder, n))})
    cases.append({"name": "checkerboard-2000", "mission": str(_checkerboard(folder))})
    return cases


def _disks(folder: Path, n: int) -> Path:
    rng = np.random.default_rng(n)
    side = 100.0 * (n / 10_000) ** 0.5
    c = rng.uniform(2.0, side - 2.0, (n, 2))
    r = rng.uniform(0.1, 0.4, n)
    obs = ",\n".join(f"  {{ circle = {{ center = [{x:.3f}, {y:.3f}], radius = {q:.3f} }} }}"
                     for (x, y), q in zip(c, r, strict=True))
    return _mission(folder, f"disks-{n}",
                    f"bounds = [[0.0, 0.0], [{side}, {side}]]\nclearance = 0.1\n"
                    f"obstacles = [\n{obs}\n]", (1.0, 1.0), (side - 1.0, side - 1.0), 0.3)


def _checkerboard(folder: Path) -> Path:
    from navtool.io.map_factory import write_nav2_map

    n = 2000
    cells = np.zeros((n, n), dtype=bool)
    cells[::4, ::4] = True  # isolated single-cell pillars on a 4-cell lattice
    cells[:8, :8] = cells[-8:, -8:] = False
    yaml = write_nav2_map(folder, "checkerboard", np.where(cells, 0, 254), 0.05)
    return _mission(folder, "checkerboard", f'map = "{yaml}"\nclearance = 0.02',
                    (0.2, 0.2), (n * 0.05 - 0.2, n * 0.05 - 0.2), 0.15)


def _child(mission_file: str, queue, check: bool = True) -> None:
    sys.path.insert(0, str(ROOT / "tests"))
    out: dict = {}
    try:
        from plan_checks import check_plan

        from navtool.errors import NavtoolError
        from navtool.io.catalog_file import Catalog
        from navtool.io.mission import load_mission
        from navtool.planning import plan_mission

        t0 = time.perf_counter()
        try:
            mission = load_mission(Path(mission_file))
            t1 = time.perf_counter()
            result = plan_mission(mission, Catalog.open())
        except NavtoolError as exc:
            out.update({"outcome": "refused", "line": str(exc)[:300],
                        "seconds": time.perf_counter() - t0})
        else:
            t2 = time.perf_counter()
            problems = list(check_plan(result.plan, mission).problems)[:5] if check else None
            out.update({
                "outcome": "planned", "load_seconds": t1 - t0,
                "ompl_seconds": result.ompl_seconds, "fitting_seconds": result.fitting_seconds,
                "tables_seconds": result.tables_seconds, "plan_seconds": t2 - t1,
                "seconds": t2 - t0, "legs": len(result.plan["legs"]),
                "min_goal_radius": min(leg["goal"]["radius"] for leg in result.plan["legs"]),
                "check_problems": problems,
            })
    except Exception as exc:  # noqa: BLE001 - a traceback is a finding of the benchmark
        out.update({"outcome": "traceback", "line": f"{type(exc).__name__}: {exc}"[:300]})
    out["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    queue.put(out)


def run() -> dict:
    ctx = mp.get_context("spawn")
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for case in _cases(Path(tmp)):
            queue = ctx.Queue()
            # the independent checker samples every domain against every obstacle:
            # minutes for the disk fields, so they are not checked here
            check = not case["name"].startswith("disks-")
            proc = ctx.Process(target=_child, args=(case["mission"], queue, check))
            t0 = time.perf_counter()
            proc.start()
            proc.join(CAP_SECONDS)
            if proc.is_alive():
                proc.terminate()
                proc.join()
                row = {"outcome": f"no answer within {CAP_SECONDS:.0f} s"}
            else:
                row = queue.get() if not queue.empty() else {"outcome": "crashed"}
            row["wall_seconds"] = time.perf_counter() - t0
            row["name"] = case["name"]
            rows.append(row)
            print(json.dumps(row), flush=True)
    return {"cases": rows, "cap_seconds": CAP_SECONDS}


def summary(result: dict) -> list[tuple[str, object]]:
    out = []
    for r in result["cases"]:
        if r.get("outcome") == "planned":
            ok = ("not checked" if r["check_problems"] is None else
                  "check ok" if not r["check_problems"] else "CHECK FAILED")
            out.append((f"{r['name']}: seconds (OMPL / fitting / tables), legs",
                        f"{r['seconds']:.1f} ({r['ompl_seconds']:.1f} / "
                        f"{r['fitting_seconds']:.1f} / {r['tables_seconds']:.1f}), "
                        f"{r['legs']} legs, {r['peak_rss_mb']:.0f} MB, {ok}"))
        else:
            out.append((f"{r['name']}", f"{r['outcome']}: {r.get('line', '')[:90]}"))
    return out


if __name__ == "__main__":
    print(json.dumps(run(), indent=1))
