r"""Nav2 / ROS 2 files for a plan: waypoints, a path, a keepout mask and its filter params.

Plain files, no ROS installation needed (docs/nav2.md says how to use them):

``waypoints.yaml``
    The goals q_1 … q_N in the format of the Nav2 RViz panel's *Save/Load waypoints*
    (``nav2_rviz_plugins/src/nav2_panel.cpp``): ``waypoints: {waypoint0: {pose: [x, y,
    z], orientation: [w, x, y, z]}, …}`` — note the panel's order w, x, y, z.
``path.yaml``
    q_0 … q_N as a ``nav_msgs/msg/Path`` message (``header.frame_id: map``, ``poses`` of
    ``geometry_msgs/msg/PoseStamped``), the shape ``ros2 topic pub`` accepts.
``keepout_mask.pgm`` + ``keepout_mask.yaml``
    A Nav2 map (trinary, 0 = lethal, 254 = free) on the mission map's own origin and
    resolution, lethal everywhere outside the union of the legs' domains.
``keepout_params.yaml``
    Parameters of ``costmap_filter_info_server`` (type 0: keepout, base 0, multiplier 1),
    of the mask's ``map_server`` and of the costmap's ``KeepoutFilter`` plugin.

Yaw. Pose k ≥ 1 faces along the leg that ends there: ψ_k = atan2(q_k − q_{k−1}).
Pose 0 (the start, in ``path.yaml`` only) takes the car's start heading, or for the
integrator the yaw of leg 1. Orientation is the quaternion of a rotation ψ about z,
(x, y, z, w) = (0, 0, sin ψ/2, cos ψ/2).

Mask rule. A cell is free when the whole cell lies inside one leg's domain D_i; it is
lethal otherwise. Superellipses with p ≥ 2 are convex, so a cell lies in D_i exactly when
its four corners do (corners are tested with the domain's level function F < 1). A
robot whose reference point stays in free cells therefore stays inside the certified
corridor ⋃ D_i. The grid is the mission map's (origin, yaw, resolution, size); for a
mission without a map it covers the workspace's bounding box from its lower-left corner
at ``DEFAULT_RESOLUTION`` (0.05 m, the resolution of the Nav2 sample maps) unless another
resolution is given, and is refused above ``MAX_MASK_CELLS`` cells.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import yaml

from navtool.core.superellipse import Superellipse
from navtool.errors import InputError
from navtool.io.maps import FREE, OCCUPIED, OccupancyGrid

__all__ = [
    "DEFAULT_RESOLUTION",
    "MAX_MASK_CELLS",
    "NAV2_FILES",
    "waypoint_poses",
    "yaw_quaternion",
    "waypoints_yaml",
    "path_yaml",
    "mask_grid",
    "keepout_mask",
    "mask_pgm",
    "mask_yaml",
    "filter_params_yaml",
    "nav2_files",
    "find_mission",
]

#: Cell side (m) of the mask of a mission without a map.
DEFAULT_RESOLUTION = 0.05
#: Most cells a mask may have (a 6000 × 6000 grid: 36 MB of PGM).
MAX_MASK_CELLS = 36_000_000
#: The files written, in order.
NAV2_FILES = ("waypoints.yaml", "path.yaml", "keepout_mask.pgm", "keepout_mask.yaml",
              "keepout_params.yaml")

_MASK_LETHAL_PIXEL = 0
_MASK_FREE_PIXEL = 254


def _planar(plan: dict) -> None:
    dim = len(plan["goal"]["center"])
    if dim != 2:
        raise InputError(f"Nav2 is planar: this plan is {dim}-D", field="goal.center")


def waypoint_poses(plan: dict) -> np.ndarray:
    """Poses (x, y, ψ) of the plan's waypoints q_0 … q_N.

    Parameters
    ----------
    plan
        A validated ``navtool.plan/2`` dict (2-D).

    Returns
    -------
    numpy.ndarray
        Shape ``(N + 1, 3)``; ψ_k = atan2(q_k − q_{k−1}) for k ≥ 1, ψ_0 the car's start
        heading or else ψ_1.
    """
    _planar(plan)
    q = np.asarray(plan["waypoints"], dtype=float)[:, :2]
    d = np.diff(q, axis=0)
    yaw = np.arctan2(d[:, 1], d[:, 0])
    start = plan["start"]
    yaw0 = float(start[2]) if len(start) >= 3 else float(yaw[0])
    return np.column_stack([q, np.concatenate([[yaw0], yaw])])


def yaw_quaternion(yaw: float) -> tuple[float, float, float, float]:
    """Unit quaternion (x, y, z, w) of a rotation by ``yaw`` about the z axis."""
    return (0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0))


def _dump(doc) -> str:
    return yaml.safe_dump(doc, sort_keys=False, default_flow_style=None, width=100)


def waypoints_yaml(plan: dict) -> str:
    """The goals q_1 … q_N as the Nav2 RViz panel's waypoint file."""
    poses = waypoint_poses(plan)[1:]
    wps = {}
    for k, (x, y, psi) in enumerate(poses):
        qx, qy, qz, qw = yaw_quaternion(float(psi))
        wps[f"waypoint{k}"] = {"pose": [float(x), float(y), 0.0],
                               "orientation": [qw, qx, qy, qz]}
    return _header(plan) + _dump({"waypoints": wps})


def path_yaml(plan: dict, frame_id: str = "map") -> str:
    """q_0 … q_N as a ``nav_msgs/msg/Path`` message in YAML."""
    stamp = {"sec": 0, "nanosec": 0}
    poses = []
    for x, y, psi in waypoint_poses(plan):
        qx, qy, qz, qw = yaw_quaternion(float(psi))
        poses.append({
            "header": {"stamp": dict(stamp), "frame_id": frame_id},
            "pose": {"position": {"x": float(x), "y": float(y), "z": 0.0},
                     "orientation": {"x": qx, "y": qy, "z": qz, "w": qw}},
        })
    return _header(plan) + _dump({"header": {"stamp": stamp, "frame_id": frame_id},
                                  "poses": poses})


def _header(plan: dict) -> str:
    m = plan.get("mission", {})
    name = " ".join(str(m.get("name") or m.get("file") or "").split())[:80]
    return (f"# navtool export-nav2: mission {name!r}, {len(plan['legs'])} legs "
            f"(mission sha256 {str(m.get('sha256', ''))[:16]})\n")


def mask_grid(mission, resolution: float | None = None) -> OccupancyGrid:
    """The grid of the keepout mask: the mission map's own, or one over the workspace.

    Parameters
    ----------
    mission
        A :class:`navtool.io.mission.Mission` (2-D).
    resolution
        Cell side for a mission without a map (default :data:`DEFAULT_RESOLUTION`);
        a map carries its own, so giving one there is an error.

    Returns
    -------
    OccupancyGrid
        Origin, yaw, resolution and shape of the mask (its ``data`` all free).

    Raises
    ------
    InputError
        A 1-D/3-D mission, a resolution given with a map, or more than
        :data:`MAX_MASK_CELLS` cells.
    """
    if mission.dim != 2:
        raise InputError(f"Nav2 is planar: this mission is {mission.dim}-D",
                         file=str(mission.source), field="workspace.bounds")
    occ = mission.occupancy
    if occ is not None:
        if resolution is not None:
            raise InputError("the mission's map sets the mask's grid; a resolution "
                             "applies to missions without a map", file=str(mission.source),
                             field="workspace.map")
        rows, cols, res, origin = occ.rows, occ.cols, occ.resolution, occ.origin
    else:
        res = DEFAULT_RESOLUTION if resolution is None else float(resolution)
        if not (res > 0 and math.isfinite(res)):
            raise InputError(f"expected a resolution > 0, got {res}")
        lo, hi = np.asarray(mission.bounds[0], float), np.asarray(mission.bounds[1], float)
        cols_f, rows_f = np.ceil((hi - lo) / res - 1e-9)
        if cols_f * rows_f > MAX_MASK_CELLS:
            raise InputError(f"a mask of {int(cols_f)} x {int(rows_f)} cells at "
                             f"{res:g} m exceeds {MAX_MASK_CELLS:,} cells; give a "
                             "coarser resolution", file=str(mission.source),
                             field="workspace.bounds")
        rows, cols, origin = int(rows_f), int(cols_f), (float(lo[0]), float(lo[1]), 0.0)
    if rows * cols > MAX_MASK_CELLS:
        raise InputError(f"the map has {rows * cols:,} cells, more than a mask may "
                         f"({MAX_MASK_CELLS:,})", file=str(mission.source),
                         field="workspace.map")
    return OccupancyGrid(np.zeros((rows, cols), dtype=np.int8), float(res),
                         tuple(float(v) for v in origin))


def _domains(plan: dict) -> list[Superellipse]:
    out = []
    for leg in plan["legs"]:
        d = leg["domain"]
        out.append(Superellipse.make(d["center"], d["semi_axes"], d["exponent"],
                                     d.get("angle", 0.0)))
    return out


def keepout_mask(plan: dict, grid: OccupancyGrid) -> np.ndarray:
    """Lethal cells of the mask: those not wholly inside one leg's domain.

    Parameters
    ----------
    plan
        A validated 2-D plan dict.
    grid
        The mask's grid (:func:`mask_grid`); row 0 is the bottom row.

    Returns
    -------
    numpy.ndarray
        Boolean ``(rows, cols)``: True where lethal.
    """
    _planar(plan)
    free = np.zeros((grid.rows, grid.cols), dtype=bool)
    for dom in _domains(plan):
        # the domain lies in the disk of radius |a| about its centre: cells near it only
        reach = float(np.hypot(*dom.semi_axes))
        c = np.asarray(dom.center)
        box = np.array([[c[0] - reach, c[1] - reach], [c[0] + reach, c[1] - reach],
                        [c[0] - reach, c[1] + reach], [c[0] + reach, c[1] + reach]])
        cells = grid.to_cells(box)
        c0, r0 = np.maximum(np.floor(cells.min(axis=0)).astype(int) - 1, 0)
        c1 = min(int(np.ceil(cells[:, 0].max())) + 1, grid.cols)
        r1 = min(int(np.ceil(cells[:, 1].max())) + 1, grid.rows)
        if c0 >= c1 or r0 >= r1:
            continue
        cc, rr = np.meshgrid(np.arange(c0, c1 + 1), np.arange(r0, r1 + 1))
        corners = grid.to_world(np.column_stack([cc.ravel(), rr.ravel()]).astype(float))
        inside = dom.contains(corners).reshape(cc.shape)
        whole = inside[:-1, :-1] & inside[:-1, 1:] & inside[1:, :-1] & inside[1:, 1:]
        free[r0:r1, c0:c1] |= whole
    return ~free


def mask_pgm(lethal: np.ndarray) -> bytes:
    """The mask as a binary PGM (P5): 0 lethal, 254 free, top image row = top map row."""
    lethal = np.asarray(lethal, dtype=bool)
    rows, cols = lethal.shape
    pixels = np.where(lethal, _MASK_LETHAL_PIXEL, _MASK_FREE_PIXEL).astype(np.uint8)[::-1]
    return f"P5\n# navtool keepout mask\n{cols} {rows}\n255\n".encode("ascii") \
        + pixels.tobytes()


def mask_yaml(grid: OccupancyGrid, image: str = "keepout_mask.pgm") -> str:
    """The mask's map_server YAML (trinary; thresholds those of Nav2's map_saver)."""
    doc = {"image": image, "mode": "trinary", "resolution": float(grid.resolution),
           "origin": [float(v) for v in grid.origin], "negate": 0,
           "occupied_thresh": 0.65, "free_thresh": 0.196}
    return _dump(doc)


def filter_params_yaml(mask_file: str = "keepout_mask.yaml") -> str:
    """Nav2 parameters: the mask server, the filter info server (type 0) and the plugin."""
    doc = {
        "keepout_filter_mask_server": {"ros__parameters": {
            "topic_name": "keepout_filter_mask", "frame_id": "map",
            "yaml_filename": mask_file}},
        "keepout_costmap_filter_info_server": {"ros__parameters": {
            "type": 0, "filter_info_topic": "keepout_costmap_filter_info",
            "mask_topic": "keepout_filter_mask", "base": 0.0, "multiplier": 1.0}},
        "global_costmap": {"global_costmap": {"ros__parameters": {
            "filters": ["keepout_filter"],
            "keepout_filter": {"plugin": "nav2_costmap_2d::KeepoutFilter",
                               "enabled": True,
                               "filter_info_topic": "keepout_costmap_filter_info"}}}},
        "local_costmap": {"local_costmap": {"ros__parameters": {
            "filters": ["keepout_filter"],
            "keepout_filter": {"plugin": "nav2_costmap_2d::KeepoutFilter",
                               "enabled": True,
                               "filter_info_topic": "keepout_costmap_filter_info"}}}},
    }
    return ("# Merge into your Nav2 parameters; start map_server (as "
            "keepout_filter_mask_server)\n# and costmap_filter_info_server with it "
            "(docs/nav2.md).\n") + _dump(doc)


def nav2_files(plan: dict, mission, resolution: float | None = None
               ) -> tuple[dict[str, str | bytes], OccupancyGrid, np.ndarray]:
    """Every Nav2 file of a plan.

    Parameters
    ----------
    plan
        A validated 2-D plan dict.
    mission
        Its mission (for the map's grid or the workspace bounds).
    resolution
        Mask resolution for a mission without a map (see :func:`mask_grid`).

    Returns
    -------
    (files, grid, lethal)
        File name → content (:data:`NAV2_FILES`), the mask's grid and its lethal cells.
    """
    grid = mask_grid(mission, resolution)
    lethal = keepout_mask(plan, grid)
    files: dict[str, str | bytes] = {
        "waypoints.yaml": waypoints_yaml(plan),
        "path.yaml": path_yaml(plan),
        "keepout_mask.pgm": mask_pgm(lethal),
        "keepout_mask.yaml": mask_yaml(grid),
        "keepout_params.yaml": filter_params_yaml(),
    }
    return files, OccupancyGrid(np.where(lethal, OCCUPIED, FREE).astype(np.int8),
                                grid.resolution, grid.origin), lethal


def find_mission(plan: dict, plan_path: str | Path | None = None,
                 mission_path: str | Path | None = None):
    """Load the plan's mission and check it is the one the plan was made from.

    The file is ``mission_path`` if given, else the plan's ``mission.file`` — as written,
    then relative to the plan's folder. Its sha256 must match ``mission.sha256``.

    Raises
    ------
    InputError
        The mission cannot be found, or its bytes changed since the plan was made.
    """
    from navtool.io.mission import load_mission

    recorded = plan.get("mission", {})
    if mission_path is None:
        name = recorded.get("file")
        if not isinstance(name, str) or not name:
            raise InputError("the plan names no mission file; give it explicitly",
                             file=None if plan_path is None else str(plan_path),
                             field="mission.file")
        candidates = [Path(name)]
        if plan_path is not None and not Path(name).is_absolute():
            candidates.append(Path(plan_path).parent / name)
        found = next((p for p in candidates if p.is_file()), None)
        if found is None:
            raise InputError(f"mission file {name} not found (looked in the current "
                             "folder and beside the plan); give it explicitly",
                             file=None if plan_path is None else str(plan_path),
                             field="mission.file")
        mission_path = found
    mission = load_mission(mission_path)
    want = recorded.get("sha256")
    if want is not None and want != mission.sha256:
        raise InputError(f"is not the plan's mission: sha256 {mission.sha256[:16]}…, the "
                         f"plan records {str(want)[:16]}… (edited since planning?)",
                         file=str(mission_path))
    return mission
