"""The public Python API: missions, plans and certificates as objects (docs/api.md).

>>> import navtool
>>> mission = navtool.load_mission("missions/particle_1d.toml")
>>> plan = navtool.plan(mission)
>>> cert = navtool.certify(plan, paths=256, seed=1, grid=False, composable=False)
>>> 0.0 < cert.lower_bound <= cert.success <= 1.0
True

Every ``navtool`` command is a client of this module (as rasterio's ``rio`` is of
rasterio): the command parses its arguments, calls one function here and prints. The
objects wrap the file formats (``navtool.mission/1`` TOML, ``navtool.plan/2`` and
``navtool.certificate/2`` JSON); ``from_file`` validates exactly as the commands do and
``save`` writes atomically. Errors are :class:`navtool.errors.NavtoolError` subclasses
whose message names the file and the field.
"""

from __future__ import annotations

import hashlib
import json
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

__all__ = [
    "Mission",
    "Plan",
    "Certificate",
    "load_mission",
    "plan",
    "certify",
    "export_firmware",
    "export_nav2",
    "resume_settings",
]

PathLike = str | Path


@dataclass(frozen=True, eq=False)
class Mission:
    """A validated mission (format ``navtool.mission/1``).

    Attributes
    ----------
    spec
        The parsed mission (:class:`navtool.io.mission.Mission`: workspace, vehicle,
        start, goal, planner, free space).
    text
        The TOML source, byte for byte what :meth:`save` writes.

    Examples
    --------
    >>> from navtool import Mission
    >>> m = Mission.from_toml('''
    ... format = "navtool.mission/1"
    ... [workspace]
    ... bounds = [[0.0, 0.0], [4.0, 3.0]]
    ... [vehicle]
    ... model = "single-integrator"
    ... sigma = 0.1
    ... control_rate = 20.0
    ... [mission]
    ... start = [0.5, 0.5]
    ... goal = [3.5, 2.5]
    ... goal_radius = 0.2
    ... ''')
    >>> m.dim, m.spec.vehicle.name
    (2, 'single-integrator')
    """

    spec: Any
    text: str

    @classmethod
    def from_file(cls, path: PathLike, limits=None) -> Mission:
        """Read and validate a mission file (relative map paths resolve beside it).

        ``limits``: the planning budgets (:class:`navtool.io.limits.Limits`; default:
        the documented defaults, docs/hostile-input.md).
        """
        from navtool.io.mission import load_mission as _load
        from navtool.io.reading import read_capped

        raw = read_capped(path, "mission")  # read once: the text is what was validated
        spec = _load(path, limits, text=raw)
        return cls(spec, raw.decode("utf-8"))

    @classmethod
    def from_toml(cls, text: str, base: PathLike = ".") -> Mission:
        """A mission held in memory; relative map paths resolve against ``base``."""
        from navtool.io.mission import load_mission as _load

        return cls(_load(Path(base) / "<memory>.toml", text=text), text)

    @property
    def source(self) -> Path:
        """The file the mission was read from (``<memory>.toml`` for text)."""
        return self.spec.source

    @property
    def name(self) -> str:
        """The mission's name ("" when absent)."""
        return self.spec.name

    @property
    def dim(self) -> int:
        """Spatial dimension of the workspace."""
        return self.spec.dim

    @property
    def sha256(self) -> str:
        """SHA-256 of the mission's bytes (what a plan records)."""
        return self.spec.sha256

    def to_toml(self) -> str:
        """The mission's TOML text."""
        return self.text

    def to_json(self) -> str:
        """The mission's keys as JSON (the parsed TOML document)."""
        import tomllib

        return json.dumps(tomllib.loads(self.text), indent=1) + "\n"

    def save(self, path: PathLike) -> None:
        """Write the TOML text to ``path`` atomically."""
        from navtool.io.atomic import atomic_write_text

        atomic_write_text(path, self.text)


@dataclass(eq=False)
class Plan:
    """A plan (format ``navtool.plan/2``): waypoints, one domain and table per leg.

    Attributes
    ----------
    data
        The plan document (docs/plan-format.md).
    path
        The file it was read from or last saved to, else ``None``.
    mission
        The mission it was made from, when known (needed by :func:`export_nav2`; read
        from ``data["mission"]["file"]`` otherwise).
    free_geometry
        The free space as shapely geometry (2-D plans made in this process), for
        pictures.
    ompl_seconds, fitting_seconds
        Time spent in OMPL and in domain fitting (plans made in this process).
    certificate
        With ``plan(..., require=P)``: the certificate of the plan's last round.
    requirement
        With ``plan(..., require=P)``: ``{required, confidence, decision, rounds,
        infeasible}`` (docs/law.md, "plan --require").

    Examples
    --------
    >>> import navtool
    >>> p = navtool.plan(navtool.load_mission("missions/particle_1d.toml"))
    >>> len(p.legs), p.data["format"]
    (1, 'navtool.plan/2')
    >>> navtool.Plan.from_json(p.to_json()).data == p.data
    True
    """

    data: dict
    path: Path | None = None
    mission: Mission | None = None
    free_geometry: Any = None
    ompl_seconds: float | None = None
    fitting_seconds: float | None = None
    certificate: Certificate | None = None
    requirement: dict | None = None
    _raw: bytes | None = field(default=None, repr=False)

    @classmethod
    def from_file(cls, path: PathLike) -> Plan:
        """Read and validate plan.json."""
        from navtool.io.plan_file import read_plan

        path = Path(path)
        data = read_plan(path)
        return cls(data, path=path, _raw=path.read_bytes())

    @classmethod
    def from_json(cls, text: str) -> Plan:
        """A plan from its JSON text (validated as a file would be)."""
        import tempfile

        from navtool.io.plan_file import read_plan

        with tempfile.TemporaryDirectory() as tmp:
            tmp_path = Path(tmp) / "plan.json"
            tmp_path.write_text(text, encoding="utf-8")
            data = read_plan(tmp_path)
        return cls(data, _raw=text.encode("utf-8"))

    @property
    def legs(self) -> list[dict]:
        """The legs, in order (start and goal sets, domain, table, expected cost)."""
        return self.data["legs"]

    @property
    def waypoints(self) -> list[list[float]]:
        """q_0 … q_N."""
        return self.data["waypoints"]

    def to_json(self) -> str:
        """The plan as JSON text (what :meth:`save` writes, unless read from a file)."""
        if self._raw is not None:
            return self._raw.decode("utf-8")
        return json.dumps(self.data, indent=1, allow_nan=False) + "\n"

    @property
    def sha256(self) -> str:
        """SHA-256 of the plan's bytes (what a certificate records)."""
        return hashlib.sha256(self.to_json().encode("utf-8")).hexdigest()

    def save(self, path: PathLike) -> None:
        """Write plan.json atomically (and remember the path)."""
        from navtool.io.atomic import atomic_write_text

        atomic_write_text(path, self.to_json())
        self.path = Path(path)

    def free_space_geometry(self):
        """The 2-D free space as shapely geometry (from the mission), or ``None``."""
        if self.free_geometry is not None or len(self.data["goal"]["center"]) != 2:
            return self.free_geometry
        try:
            spec = self.mission.spec if self.mission is not None else \
                _find_mission_spec(self)
        except Exception:  # the mission file may have moved: draw without obstacles
            return None
        return getattr(spec.free_space(), "geometry", None)

    def draw(self, path: PathLike) -> None:
        """Draw obstacles, path, waypoints, goal sets and domains to an image file."""
        from navtool.io.pictures import draw_plan

        draw_plan(self.data, path, self.free_space_geometry())

    def placed_legs(self, tables: PathLike | None = None):
        """``(model, control_rate, legs)``: the vehicle and the tables placed on the legs."""
        from navtool.io.plan_file import place_legs

        return place_legs(self.data, tables, source=self.path)


@dataclass(eq=False)
class Certificate:
    """A certificate (format ``navtool.certificate/2``).

    Attributes
    ----------
    data
        The certificate document (docs/certificate-format.md).
    path
        The file it was read from or last saved to, else ``None``.

    Examples
    --------
    >>> import navtool
    >>> p = navtool.plan(navtool.load_mission("missions/particle_1d.toml"))
    >>> c = navtool.certify(p, paths=256, seed=2, require=0.5, grid=False)
    >>> c.decision, c.paths
    ('PASS', 256)
    """

    data: dict
    path: Path | None = None

    @classmethod
    def from_file(cls, path: PathLike) -> Certificate:
        """Read a certificate (or a checkpoint) and check its format."""
        from navtool.io.certificate_file import read_certificate

        return cls(read_certificate(path), path=Path(path))

    @property
    def decision(self) -> str | None:
        """``"PASS"``, ``"FAIL"``, or ``None`` (no requirement, or undecided)."""
        return self.data["mission"].get("decision")

    @property
    def success(self) -> float:
        """The end-to-end success estimate from the start."""
        return self.data["mission"]["success"]["estimate"]

    @property
    def lower_bound(self) -> float:
        """The anytime-valid lower bound on the end-to-end success, at the confidence."""
        return self.data["mission"]["lower_bound"]

    @property
    def paths(self) -> int:
        """End-to-end paths simulated."""
        return int(self.data["paths"])

    def to_json(self) -> str:
        """The certificate as JSON text (what :meth:`save` writes)."""
        from navtool.io.certificate_file import json_safe

        return json.dumps(json_safe(self.data), indent=1, allow_nan=False) + "\n"

    def draw(self, path: PathLike, plan: Plan | PathLike, *, samples: int = 16,
             tables: PathLike | None = None) -> None:
        """Draw re-simulated sample paths over the plan and their input histories.

        The paths are the certificate's first ``samples`` end-to-end paths (same seed
        and step), so the picture shows paths of the run it certifies.
        """
        import numpy as np

        from navtool.core.simulate import simulate
        from navtool.io.pictures import draw_certificate

        p = _as_plan(plan)
        _model, rate, legs = p.placed_legs(tables)
        x0 = np.asarray(p.data["start"], dtype=float)
        res = simulate(legs, np.repeat(x0[None], samples, axis=0), control_rate=rate,
                       seed=int(self.data["seed"]), record=samples,
                       dt=self.data.get("step"))
        trajs = [tr.states for tr in res.trajectories]
        inputs = [(tr.t, tr.inputs) for tr in res.trajectories]
        draw_certificate(p.data, self.data, path, p.free_space_geometry(), trajs, inputs)

    def save(self, path: PathLike) -> None:
        """Write certificate.json atomically (and remember the path)."""
        from navtool.io.certificate_file import write_certificate

        write_certificate(self.data, path)
        self.path = Path(path)


# ----------------------------------------------------------------------- functions
def load_mission(path: PathLike, limits=None) -> Mission:
    """Read and validate a mission file.

    Parameters
    ----------
    path
        A ``navtool.mission/1`` TOML file (docs/mission-format.md).
    limits
        Planning budgets (:class:`navtool.io.limits.Limits`): obstacles, map cells,
        extent over clearance, memory; default the documented limits
        (docs/hostile-input.md). Beyond one: a :class:`navtool.errors.LimitError`.

    Returns
    -------
    Mission

    Raises
    ------
    navtool.errors.InputError
        Any bad key or value; the message names the file and the dotted key.

    Examples
    --------
    >>> import navtool
    >>> navtool.load_mission("missions/two_disks.toml").name
    'two disks (paper Fig. 2)'
    """
    return Mission.from_file(path, limits)


def _as_mission(mission: Mission | PathLike) -> Mission:
    return mission if isinstance(mission, Mission) else Mission.from_file(mission)


def _find_mission_spec(p: Plan):
    from navtool.io.nav2_export import find_mission

    return find_mission(p.data, p.path)


def resume_settings(resume: PathLike, plan: Plan | PathLike,
                    tables: PathLike | None = None) -> dict:
    """The settings of a run to resume, checked against ``plan``.

    Returns the seed, confidence, require, dt, composable, paths (its budget) and
    output (where it was going).
    """
    from navtool.io.certificate_file import read_resume_state

    p = _as_plan(plan)
    prev, state = read_resume_state(resume, len(p.legs), p.sha256)
    o = state.options
    return {"seed": o["seed"], "confidence": o["confidence"], "require": o["required"],
            "dt": o["dt"], "composable": o["composable"],
            "paths": int(prev["settings"]["paths_budget"]), "output": prev.get("output")}


def _as_plan(plan: Plan | PathLike) -> Plan:
    return plan if isinstance(plan, Plan) else Plan.from_file(plan)


def plan(mission: Mission | PathLike, *, tables: PathLike | None = None,
         progress: Callable[[str], None] | None = None, require: float | None = None,
         confidence: float = 0.95, paths: int = 4096, seed: int = 1, rounds: int = 4,
         workers: int | None = None, output: PathLike | None = None,
         sample_progress: Callable[[int, int], None] | None = None) -> Plan:
    """Plan a mission: OMPL waypoints, the maximal domain, a table and a law per leg.

    Parameters
    ----------
    mission
        A :class:`Mission` or a mission file.
    tables
        Catalog folder (default: ``$NAVTOOL_TABLES`` or the shipped ``tables/``).
    progress
        Called with a short message at each stage.
    require
        A required end-to-end success P: plan, certify, raise the margins of the legs
        that lose paths, and repeat (at most ``rounds`` times) until P is certified
        (docs/law.md). The plan's :attr:`Plan.certificate` and
        :attr:`Plan.requirement` say how it went.
    confidence
        Overall confidence C of the verdict (each round is certified at 1 − (1 − C)/K).
    paths, seed, rounds, workers
        Budget and root seed of each round's certification, the most rounds K, threads.
    output
        Where the plan will be saved (recorded in the certificate).
    sample_progress
        ``callable(done, total)`` while a round samples paths.

    Returns
    -------
    Plan
        Not yet saved (``plan.save(path)`` writes plan.json).

    Raises
    ------
    navtool.errors.PlanningError, navtool.errors.GeometryError
        No path, or no domain fits; the message names the mission file.

    Examples
    --------
    >>> import navtool
    >>> p = navtool.plan("missions/particle_1d.toml")
    >>> p.legs[0]["table"]["id"]
    'si1-c0p5-e0p05'
    >>> q = navtool.plan("missions/particle_1d.toml", require=0.9, paths=512)
    >>> q.requirement["decision"], q.certificate.decision
    ('PASS', 'PASS')
    """
    from navtool.errors import GeometryError, PlanningError
    from navtool.io.catalog_file import Catalog
    from navtool.planning import plan_for_requirement, plan_mission

    m = _as_mission(mission)
    catalog = Catalog.open(tables)
    try:
        if require is None:
            result = plan_mission(m.spec, catalog, progress=progress)
        else:
            result = plan_for_requirement(m.spec, catalog, require, confidence, paths=paths,
                                          seed=seed, rounds=rounds, tables_dir=tables,
                                          workers=workers, progress=progress,
                                          sample_progress=sample_progress)
    except (PlanningError, GeometryError) as exc:
        raise type(exc)(f"{m.source}: {exc}") from None
    out = Plan(result.plan, mission=m, free_geometry=result.free_geometry,
               ompl_seconds=result.ompl_seconds, fitting_seconds=result.fitting_seconds)
    if require is not None:
        from navtool.io.certificate_file import certificate_json

        doc = certificate_json(result.certificate, plan_file=output or "<memory>",
                               plan_sha256=out.sha256, plan=out.data)
        doc["selection"] = result.selection_json(confidence, rounds)
        out.certificate = Certificate(doc)
        out.requirement = {"required": require, "confidence": confidence,
                           "decision": result.decision,
                           "rounds": [r.to_json() for r in result.rounds],
                           "infeasible": result.infeasible,
                           "best_lower_bound": result.best_lower_bound}
    return out


def certify(plan: Plan | PathLike, *, paths: int = 4000, seed: int = 1,
            confidence: float = 0.95, require: float | None = None,
            workers: int | None = None, dt: float | None = None, grid: bool = True,
            grid_cells: int = 128, composable: bool = True,
            resume: PathLike | None = None, checkpoint: PathLike | None = None,
            output: PathLike | None = None, timings: bool = False, tables: PathLike | None = None,
            progress: Callable[[int, int], None] | None = None) -> Certificate:
    """Certify a plan by closed-loop Monte Carlo under the bounded inputs.

    Parameters
    ----------
    plan
        A :class:`Plan` or a plan file.
    paths
        Budget of end-to-end paths (rounded up to blocks of 256).
    seed
        Root seed of every random stream (the same seed gives the same certificate).
    confidence
        Confidence of every bound and of the verdict.
    require
        Required end-to-end success: PASS/FAIL from the anytime-valid confidence
        sequence, stopping at the first block that decides.
    workers
        Simulation threads (the result does not depend on it).
    dt
        Euler–Maruyama step in seconds (default: from Σ, the domains and the rate).
    grid, grid_cells
        Also solve each leg's closed-loop PDE on a grid of that many cells along the
        leg axis.
    composable
        Also bound every leg from sampled starts on the previous goal set.
    resume
        A certificate or checkpoint to continue; its seed, confidence, requirement, step
        and composable setting are used (the arguments given for them are ignored).
    checkpoint
        Where to keep the finished blocks if the run is interrupted (SIGINT/SIGTERM,
        KeyboardInterrupt): the exception is re-raised with ``checkpoint`` and
        ``partial_paths`` set on it.
    output
        Where the finished certificate will be saved (recorded in a checkpoint, so
        that a resumed run knows).
    timings
        Record wall-clock seconds in the certificate (it is then not byte-reproducible).
    tables
        Catalog folder.
    progress
        ``callable(done, total)`` in paths.

    Returns
    -------
    Certificate
        Not yet saved (``cert.save(path)``).

    Examples
    --------
    >>> import navtool
    >>> c = navtool.certify(navtool.plan("missions/particle_1d.toml"), paths=256,
    ...                     seed=1, grid=False, composable=False)
    >>> c.paths, c.data["seed"], c.decision is None
    (256, 1, True)
    """
    from navtool.core.certification import certify as run_certify
    from navtool.core.closed_loop import closed_loop_table
    from navtool.core.simulate import default_dt, default_time_cap
    from navtool.io.certificate_file import (
        certificate_json,
        read_resume_state,
        write_certificate,
    )
    from navtool.io.limits import check_simulation_step

    p = _as_plan(plan)
    _model, rate, legs = p.placed_legs(tables)
    sha = p.sha256
    plan_file = p.path if p.path is not None else "<memory>"
    state = None
    if resume is not None:
        prev, state = read_resume_state(resume, len(legs), sha)
        opts = state.options
        seed, confidence, require = opts["seed"], opts["confidence"], opts["required"]
        dt, composable = opts["dt"], opts["composable"]
    # a run that could not finish (tiny step, 10²³ steps) is refused in one line
    check_simulation_step(dt if dt is not None else default_dt(legs, rate),
                          [default_time_cap(leg) for leg in legs], file=str(plan_file))
    closed = None
    grid_seconds = [0.0]
    if grid:
        def closed(placed):
            t0 = time.perf_counter()
            try:
                return closed_loop_table(placed, cells=grid_cells)
            finally:
                grid_seconds[0] += time.perf_counter() - t0

    t_start = time.perf_counter()
    try:
        cert = run_certify(legs, p.data["start"], control_rate=rate, paths=paths,
                           seed=seed, confidence=confidence, require=require,
                           workers=workers, closed_loop_grid=closed, dt=dt,
                           composable=composable, resume=state,
                           window=max(2, workers or 2), progress=progress)
    except BaseException as exc:  # noqa: B036 — keep the finished blocks, then re-raise
        partial = getattr(exc, "partial_certificate", None)
        if partial is None or checkpoint is None:
            raise
        write_certificate(certificate_json(partial, plan_file=plan_file, plan_sha256=sha,
                                           plan=p.data, status="interrupted",
                                           output=output), checkpoint)
        exc.checkpoint = Path(checkpoint)
        exc.partial_paths = partial.paths
        raise
    seconds = time.perf_counter() - t_start
    timing = ({"total_seconds": seconds, "grid_seconds": grid_seconds[0]}
              if timings else None)
    doc = certificate_json(cert, plan_file=plan_file, plan_sha256=sha, plan=p.data,
                           timings=timing)
    return Certificate(doc)


def export_firmware(plan: Plan | PathLike, directory: PathLike, *,
                    quantize: str | None = None, measure: bool = True,
                    tables: PathLike | None = None) -> dict:
    """Write the plan's switched controller as C99 into ``directory``.

    Parameters
    ----------
    plan
        A :class:`Plan` or a plan file.
    directory
        Folder for ``navtool_controller.h``/``.c`` and ``README.md`` (written whole or
        not at all; other files in it are left alone).
    quantize
        ``"u16"`` to store control fields as uint16 with a per-field scale and offset.
    measure
        Compile the code (when gcc is installed) to measure its size and time per step.
    tables
        Catalog folder.

    Returns
    -------
    dict
        The figures: legs, distinct tables, table and descriptor bytes, measurements.

    Examples
    --------
    >>> import navtool, tempfile, os
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     fig = navtool.export_firmware(navtool.plan("missions/particle_1d.toml"), tmp,
    ...                                   measure=False)
    ...     sorted(os.listdir(tmp))
    ['README.md', 'navtool_controller.c', 'navtool_controller.h']
    >>> fig["legs"]
    1
    """
    from navtool.firmware.figures import firmware_figures
    from navtool.firmware.generate import generate_firmware
    from navtool.io.output_dir import write_directory_atomically

    p = _as_plan(plan)
    _model, rate, legs = p.placed_legs(tables)
    mission = p.data.get("mission", {})
    name = mission.get("name") if isinstance(mission, dict) else None
    label = p.path.name if p.path is not None else "plan"
    stem = p.path.stem if p.path is not None else "plan"
    note = f"plan {label}, sha256 {p.sha256[:16]}"
    files = generate_firmware(legs, control_rate=rate, quantize=quantize,
                              mission_name=str(name or stem), source_note=note)
    write_directory_atomically(files, directory)
    fig = firmware_figures(legs, files, quantize, measure=measure)
    fig["output"] = str(directory)
    fig["files"] = sorted(files)
    return fig


def export_nav2(plan: Plan | PathLike, directory: PathLike, *,
                mission: Mission | PathLike | None = None,
                resolution: float | None = None) -> dict:
    """Write the plan's waypoints, path and keepout mask as Nav2 files (docs/nav2.md).

    Parameters
    ----------
    plan
        A 2-D :class:`Plan` or plan file.
    directory
        Folder for the files (written whole or not at all).
    mission
        The plan's mission (default: the plan's own, or the file it names, checked by
        its sha256).
    resolution
        Mask cell side in metres for a mission without a map (default 0.05).

    Returns
    -------
    dict
        What was written: files, waypoint count and the mask's grid.

    Examples
    --------
    >>> import navtool, tempfile
    >>> m = navtool.Mission.from_toml('''
    ... format = "navtool.mission/1"
    ... [workspace]
    ... bounds = [[0.0, 0.0], [4.0, 3.0]]
    ... [vehicle]
    ... model = "single-integrator"
    ... sigma = 0.1
    ... control_rate = 20.0
    ... [mission]
    ... start = [0.5, 0.5]
    ... goal = [3.5, 2.5]
    ... goal_radius = 0.2
    ... [planner]
    ... name = "rrtconnect"
    ... iterations = 500
    ... ''')
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     out = navtool.export_nav2(navtool.plan(m), tmp)
    >>> out["files"][:2], (out["mask"]["cols"], out["mask"]["rows"])
    (['waypoints.yaml', 'path.yaml'], (80, 60))
    """
    from navtool.errors import InputError
    from navtool.io.nav2_export import find_mission, nav2_files
    from navtool.io.output_dir import write_directory_atomically

    p = _as_plan(plan)
    if isinstance(mission, Mission):
        if mission.sha256 != p.data["mission"].get("sha256"):
            raise InputError(f"is not the plan's mission: sha256 {mission.sha256[:16]}…, "
                             f"the plan records {str(p.data['mission'].get('sha256'))[:16]}…",
                             file=str(mission.source))
        spec = mission.spec
    elif mission is not None:
        spec = find_mission(p.data, p.path, mission)
    elif p.mission is not None:
        spec = p.mission.spec
    else:
        spec = find_mission(p.data, p.path)
    files, grid, lethal = nav2_files(p.data, spec, resolution)
    write_directory_atomically(files, directory)
    return {"output": str(directory), "files": list(files),
            "waypoints": len(p.data["waypoints"]) - 1,
            "mask": {"cols": grid.cols, "rows": grid.rows, "resolution": grid.resolution,
                     "origin": list(grid.origin), "free_cells": int((~lethal).sum()),
                     "map": spec.occupancy is not None}}
