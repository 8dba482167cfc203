"""Closed-loop Monte Carlo of the switched controller over a sequence of legs.

The law (paper §IV, docs/design.md §2): on leg i the applied input is u = sat(u*_i(q)),
u*_i = Σ Σᵀ Gᵀ ∇log g_i (eq. 5) from leg i's table (integrator u* = σ² R c/ℓ, car
ω* = σ² ∂θ log g), held constant for one control period 1/f (zero-order hold, the
period restarting at each switch); on hitting G_i the controller switches to leg i+1
(the hybrid system of §IV.A); leaving D_i ends the path as a failure. The dynamics
are eq. (1) integrated by Euler–Maruyama, many paths at once in a compiled kernel
(:mod:`navtool.core.sim_kernels`, which also states the exit-time bias corrections).

Reproducibility: paths are cut into blocks of :data:`BLOCK` consecutive paths; block b
draws from the stream of ``SeedSequence(seed).spawn``-child b (built directly from the
spawn key, so it does not depend on how many children were spawned before), so the
result for a seed is the same on any number of threads, and the first n paths of a
run are the same whatever the total.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numba
import numpy as np

from navtool.core import sim_kernels as K
from navtool.core.models import DubinsCar, SingleIntegrator
from navtool.core.tables import PlacedTable

__all__ = [
    "BLOCK",
    "SimulationResult",
    "Trajectory",
    "simulate",
    "simulate_blocks",
    "stream_state",
    "default_dt",
    "default_time_cap",
    "block_seeds",
    "pack_legs",
    "kernel_inputs",
    "OUTCOME_NAMES",
]

#: Paths per random stream (fixed, so results do not depend on the thread count).
BLOCK = 256

OUTCOME_NAMES = {K.NOT_STARTED: "not-started", K.SUCCESS: "success", K.EXIT: "exit",
                 K.TIMEOUT: "timeout"}

#: Exit-time corrections of the integrator (see :func:`simulate`).
BOUNDARY_MODES = ("bridge", "shift", "none")

#: Recorded samples per trajectory before decimation by two.
RECORD_CAPACITY = 4096


@dataclass(frozen=True, eq=False)
class Trajectory:
    """One recorded path, sampled at control updates (decimated by powers of two).

    Parameters
    ----------
    t
        Mission time of each sample, shape ``(K,)``.
    states
        World states ``(K, n)``.
    inputs
        Applied inputs ``(K, m)`` (world frame).
    legs
        Leg index active at each sample ``(K,)``.
    """

    t: np.ndarray
    states: np.ndarray
    inputs: np.ndarray
    legs: np.ndarray


@dataclass(frozen=True, eq=False)
class SimulationResult:
    """Per-path outcomes of a closed-loop run; arrays are indexed ``[path, leg]``.

    Parameters
    ----------
    outcome
        int8 codes: 0 not started, 1 success, 2 exit (left D_i), 3 timeout.
    final_leg
        Last leg each path attempted.
    time
        Time spent on each leg (to the goal, the exit or the cap).
    cost
        Control cost per leg, ∫ ½ uᵀ(ΣΣᵀ)⁻¹u dt.
    max_input
        Largest applied input norm per leg (integrator ‖u‖, car |ω|).
    saturated_time
        Time per leg with the input on its bound.
    arrival
        World state on reaching G_i (projected onto ∂G_i), NaN if G_i was not reached.
    dt, control_rate, time_cap
        The step, the control rate and the per-leg time caps used.
    first_leg, last_leg
        The legs simulated (inclusive).
    seed
        The root seed sequence's entropy and spawn key.
    time_cost
        q ≥ 0, the law's cost per second (:mod:`navtool.core.time_cost`): the running
        cost is q + ½uᵀ(ΣΣᵀ)⁻¹u, so a leg costs ``cost + time_cost · time``
        (:meth:`total_cost`); ``cost`` stays the input energy.
    trajectories
        Recorded paths (the first ``record`` ones).
    """

    outcome: np.ndarray
    final_leg: np.ndarray
    time: np.ndarray
    cost: np.ndarray
    max_input: np.ndarray
    saturated_time: np.ndarray
    arrival: np.ndarray
    dt: float
    control_rate: float
    time_cap: np.ndarray
    first_leg: int
    last_leg: int
    seed: dict
    unbounded: bool = False
    trajectories: list[Trajectory] = field(default_factory=list)
    time_cost: float = 0.0

    def total_cost(self) -> np.ndarray:
        """Energy plus q × time per path and leg: ∫ (q + ½uᵀ(ΣΣᵀ)⁻¹u) dt."""
        return self.cost + self.time_cost * self.time

    @property
    def n_paths(self) -> int:
        """Number of paths."""
        return int(self.outcome.shape[0])

    def success(self) -> np.ndarray:
        """Paths that succeeded on every simulated leg."""
        legs = slice(self.first_leg, self.last_leg + 1)
        return np.all(self.outcome[:, legs] == K.SUCCESS, axis=1)

    def leg_counts(self, leg: int) -> dict[str, int]:
        """Counts of started paths and of each outcome on one leg."""
        o = self.outcome[:, leg]
        return {
            "started": int(np.count_nonzero(o != K.NOT_STARTED)),
            "success": int(np.count_nonzero(o == K.SUCCESS)),
            "exit": int(np.count_nonzero(o == K.EXIT)),
            "timeout": int(np.count_nonzero(o == K.TIMEOUT)),
        }


def _model_kind(model) -> int:
    if isinstance(model, SingleIntegrator):
        return 0
    if isinstance(model, DubinsCar):
        return 1
    raise TypeError(f"unsupported model {type(model).__name__}")


def default_dt(legs: Sequence[PlacedTable], control_rate: float) -> float:
    r"""Default Euler–Maruyama step: a divisor of the control period.

    .. math:: dt_{max} = \min_i \min\Big(\big(\tfrac{\lambda_i}{40}\big)^2/\sigma^2,\
              \tfrac{\lambda_i}{40\,B}\Big)

    with λ_i = ℓ_i · min(smallest semi-axis, 10 ε_i) the leg's smallest length scale
    (integrator), so that one step's noise σ√dt and drift B·dt are ≤ 2.5 % of it.
    Under the zero-order hold the input is constant over a step, so Euler–Maruyama is
    exact for the drift and the Brownian bridge of the step does not depend on it: the
    step only has to resolve the curvature of ∂D and ∂G. Both
    exit-time corrections (the Brownian-bridge crossing probability and the
    Gobet–Menozzi shift) treat the boundary as flat and the drift as frozen over one
    step; with the step's reach 1 % of the boundary's radius of curvature (≥ λ) the
    residual error is first order in dt (docs/design.md §4). Car: the heading
    noise per step σ√dt ≤ 0.05 rad and the distance per step v·dt ≤ λ_i/100 (so the
    chord of a step follows the arc within the crossing test's accuracy). The step is
    then the control period divided by ⌈period/dt_max⌉. (10 ε caps λ by the goal: a
    tiny goal sets the scale only once it is ten times smaller than the domain.)
    """
    if not control_rate > 0:
        raise ValueError("control_rate must be > 0")
    limits = []
    for placed in legs:
        leg = placed.table.leg
        ell = placed.transform.scale
        lam = ell * min(min(leg.semi_axes), 10.0 * leg.goal_radius)
        model = placed.model
        if isinstance(model, SingleIntegrator):
            limits.append((0.025 * lam / model.sigma) ** 2)
            if np.isfinite(model.input_bound):
                limits.append(0.025 * lam / model.input_bound)
        else:
            limits.append((0.05 / model.sigma) ** 2)
            limits.append(0.01 * lam / model.speed)
    dt_max = min(limits)
    period = 1.0 / control_rate
    return period / max(1, int(np.ceil(period / dt_max - 1e-9)))


def default_time_cap(placed: PlacedTable) -> float:
    r"""Default per-leg time cap: many times the leg's natural time scale.

    Integrator: 50 · (D²/σ² + D/B) with D = 2ℓ·max semi-axis the domain's diameter
    (D²/σ² bounds, up to the dimension factor, the mean exit time of Brownian motion
    from a ball of diameter D; D/B is the time to cross it at full input).
    Car: 50 · (D/v + 1/σ²) (crossing at speed v; 1/σ² is the heading decorrelation time).
    Paths reaching the cap are reported as timeouts, never as successes.
    """
    leg = placed.table.leg
    diam = 2.0 * placed.transform.scale * max(leg.semi_axes)
    model = placed.model
    if isinstance(model, SingleIntegrator):
        bound = model.input_bound
        return 50.0 * (diam**2 / model.sigma**2 + (diam / bound if np.isfinite(bound) else 0.0))
    return 50.0 * (diam / model.speed + 1.0 / model.sigma**2)


def block_seeds(seed: int | np.random.SeedSequence, first_block: int, n_blocks: int
                ) -> np.ndarray:
    """xoshiro256** states of blocks ``first_block … first_block + n_blocks − 1``.

    Block b's state is ``SeedSequence(entropy, spawn_key + (b,)).generate_state(4)``,
    i.e. the b-th child ``spawn`` would give.
    """
    root = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
    out = np.empty((n_blocks, 4), dtype=np.uint64)
    for i in range(n_blocks):
        child = np.random.SeedSequence(root.entropy, spawn_key=(*root.spawn_key,
                                                                first_block + i))
        st = child.generate_state(4, np.uint64)
        if not np.any(st):
            st[0] = np.uint64(1)
        out[i] = st
    return out


def pack_legs(legs: Sequence[PlacedTable], dt: float, boundary: str = "bridge") -> dict:
    """Flatten placed legs into the arrays the kernel reads."""
    if not legs:
        raise ValueError("need at least one leg")
    model = legs[0].model
    kind = _model_kind(model)
    d = legs[0].table.leg.dim
    bound = float(legs[0].effective_bound)
    for placed in legs:
        if placed.model != model or placed.table.leg.dim != d:
            raise ValueError("all legs of a mission must share one vehicle model")
        if float(placed.effective_bound) != bound:
            raise ValueError("all legs of a mission must share one input bound")
    ns = 3 if kind == 1 else d
    m = 1 if kind == 1 else d
    n = len(legs)
    offs = np.zeros((n, d))
    rot = np.zeros((n, d, d))
    scale = np.zeros(n)
    angle = np.zeros(n)
    semi = np.zeros((n, d))
    expo = np.zeros(n)
    pint = np.zeros(n, dtype=np.int64)
    gmax = np.zeros(n)
    goal_c = np.zeros((n, d))
    goal_r = np.zeros(n)
    g_lower = np.zeros((n, ns))
    g_spacing = np.zeros((n, ns))
    g_count = np.zeros((n, ns), dtype=np.int64)
    g_periodic = np.zeros((n, ns), dtype=np.bool_)
    f_off = np.zeros(n, dtype=np.int64)
    f_ncell = np.zeros(n, dtype=np.int64)
    lscale = np.ones((n, 3))
    chunks = []
    pos = 0
    for i, placed in enumerate(legs):
        leg, table, tr = placed.table.leg, placed.law, placed.transform
        if table.grid.ndim != ns:
            raise ValueError(f"leg {i}: table grid has {table.grid.ndim} axes, need {ns}")
        offs[i] = tr.offset
        rot[i] = tr.matrix
        scale[i] = tr.scale
        angle[i] = tr.angle
        semi[i] = leg.semi_axes
        p = 2.0 if d == 1 else float(leg.exponent)
        expo[i] = p
        pint[i] = int(p) if float(p).is_integer() and p <= 16 else -1
        gmax[i] = p * np.sqrt(np.sum(1.0 / np.asarray(leg.semi_axes) ** 2)) * 1.01
        goal_c[i] = leg.goal_center
        goal_r[i] = leg.goal_radius
        lscale[i, :d] = float(placed.law_scale)
        lo, sp, ct, per = table.grid.as_arrays()
        g_lower[i], g_spacing[i], g_count[i], g_periodic[i] = lo, sp, ct, per
        flat = np.ascontiguousarray(table.control, dtype=np.float64).reshape(-1)
        f_off[i] = pos
        f_ncell[i] = int(np.prod(ct))
        chunks.append(flat)
        pos += flat.size
    sigma = float(model.sigma)
    shift = np.zeros(n)
    if boundary not in BOUNDARY_MODES:
        raise ValueError(f"boundary must be one of {BOUNDARY_MODES}")
    if kind == 0 and boundary == "shift":
        shift = K.GM_CONSTANT * (sigma / scale) * np.sqrt(dt)
    return {
        "kind": kind, "d": d, "m": m, "ns": ns,
        "offs": offs, "rot": rot, "scale": scale, "angle": angle, "semi": semi,
        "expo": expo, "pint": pint, "gmax": gmax, "goal_c": goal_c, "goal_r": goal_r,
        "g_lower": g_lower, "g_spacing": g_spacing, "g_count": g_count,
        "g_periodic": g_periodic, "f_off": f_off, "f_ncell": f_ncell,
        "fields": np.concatenate(chunks), "sigma": sigma, "lscale": lscale,
        "speed": float(getattr(model, "speed", 0.0)), "bound": bound,
        "shift": shift, "bridge": kind == 0 and boundary == "bridge",
    }


def kernel_inputs(legs: Sequence[PlacedTable], leg: int, states: np.ndarray,
                  unbounded: bool = False) -> np.ndarray:
    """The applied world input the simulation kernel computes at world ``states``.

    Same numbers as ``legs[leg].input(states)`` (up to rounding in the frame change);
    exposed so tests can hold the kernel to the table's law.
    """
    pk = pack_legs(legs, 1.0)
    q = np.ascontiguousarray(np.atleast_2d(np.asarray(states, dtype=float)))
    out = np.empty((q.shape[0], pk["m"]))
    K.control_world(pk["kind"], pk["d"], pk["m"], leg, q, pk["offs"], pk["rot"],
                    pk["scale"], pk["angle"], pk["fields"], pk["f_off"], pk["f_ncell"],
                    pk["g_lower"], pk["g_spacing"], pk["g_count"], pk["g_periodic"],
                    pk["lscale"], pk["sigma"], pk["bound"], not unbounded, out)
    return out


def simulate(legs: Sequence[PlacedTable], starts: np.ndarray, *, control_rate: float,
             dt: float | None = None, time_cap: float | Sequence[float] | None = None,
             seed: int | np.random.SeedSequence, workers: int | None = None,
             first_leg: int = 0, last_leg: int | None = None, record: int = 0,
             unbounded: bool = False, first_path: int = 0, boundary: str = "bridge",
             controlled: bool = True, block: int = BLOCK,
             time_cost: float = 0.0) -> SimulationResult:
    """Simulate the switched closed loop from many starts.

    Parameters
    ----------
    legs
        The mission's placed tables, in order.
    starts
        World start states, one per path, shape ``(N, n)`` (or ``(n,)`` for one path).
    control_rate
        Control updates per unit time (zero-order hold over 1/control_rate).
    dt
        Euler–Maruyama step; default :func:`default_dt`. It must divide the control
        period (it is rounded to the nearest divisor).
    time_cap
        Per-leg time cap (one value or one per leg); default :func:`default_time_cap`.
    seed
        Root seed (int or SeedSequence); block b uses its b-th child stream.
    workers
        Threads (default: numba's default); the result does not depend on it.
    first_leg, last_leg
        Simulate legs ``first_leg … last_leg`` (inclusive; default to the last leg).
    record
        Record this many paths (the first ones) for plots.
    unbounded
        Apply u* without saturation.
    first_path
        Index of the first path in the stream (a multiple of ``block``): a run of
        paths ``[first_path, first_path + N)`` equals that slice of a longer run.
    boundary
        Exit-time correction of the integrator's discrete monitoring: ``"bridge"``
        (default; per step, the Brownian-bridge crossing probability
        exp(−2 e₀e₁/(σ²dt)) of the distances e₀, e₁ to ∂D and to ∂G), ``"shift"``
        (Gobet–Menozzi: ∂D moved in and ∂G out by 0.5826·σ√dt) or ``"none"`` (the
        naive estimator, to show its bias). The car always locates the crossing
        inside the step (its noise does not move the position).
    controlled
        False simulates the uncontrolled process (u = 0), for Feynman–Kac estimates.
    block
        Paths per random stream (default :data:`BLOCK`).
    time_cost
        q ≥ 0, the cost per second the law was designed for (recorded for
        :meth:`SimulationResult.total_cost`; the dynamics do not depend on it).

    Returns
    -------
    SimulationResult
    """
    if first_path % block:
        raise ValueError(f"first_path must be a multiple of {block}")
    q0 = np.atleast_2d(np.asarray(starts, dtype=float))
    n = q0.shape[0]
    nblocks = (n + block - 1) // block
    seeds = block_seeds(seed, first_path // block, nblocks)
    root = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
    return simulate_blocks(
        legs, q0, seeds, block=block, control_rate=control_rate, dt=dt, time_cap=time_cap,
        workers=workers, first_leg=first_leg, last_leg=last_leg, record=record,
        unbounded=unbounded, boundary=boundary, controlled=controlled,
        seed_info={"entropy": str(root.entropy), "spawn_key": list(root.spawn_key),
                   "first_path": int(first_path)}, time_cost=time_cost)


def stream_state(seed: int, stream: tuple[int, ...], block: int) -> np.ndarray:
    """xoshiro256** state of block ``block`` of the stream ``SeedSequence(seed)`` → ``stream``.

    The stream is the child with spawn key ``stream`` of the root seed; its block b is
    that child's b-th child (as :func:`block_seeds`), so any set of (stream, block)
    pairs can be simulated in one kernel call and still give every block its own
    numbers.
    """
    child = np.random.SeedSequence(int(seed), spawn_key=(*stream, int(block)))
    st = child.generate_state(4, np.uint64)
    if not np.any(st):
        st[0] = np.uint64(1)
    return st


def simulate_blocks(legs: Sequence[PlacedTable], starts: np.ndarray, seeds: np.ndarray, *,
                    block: int, control_rate: float, dt: float | None = None,
                    time_cap: float | Sequence[float] | None = None,
                    workers: int | None = None, first_leg: int = 0,
                    last_leg: int | None = None, record: int = 0, unbounded: bool = False,
                    boundary: str = "bridge", controlled: bool = True,
                    seed_info: dict | None = None, time_cost: float = 0.0
                    ) -> SimulationResult:
    """Simulate paths in blocks, block b (paths ``[b·block, (b+1)·block)``) on ``seeds[b]``.

    The engine under :func:`simulate`: ``seeds`` holds one xoshiro256** state per block
    (e.g. from :func:`stream_state`, blocks of different streams side by side), and
    ``starts`` one start per path. Other parameters as :func:`simulate`.
    """
    if not (np.isfinite(time_cost) and time_cost >= 0):
        raise ValueError(f"time_cost must be a finite number >= 0, got {time_cost}")
    n_legs = len(legs)
    last = n_legs - 1 if last_leg is None else int(last_leg)
    if not 0 <= first_leg <= last < n_legs:
        raise ValueError(f"need 0 <= first_leg <= last_leg < {n_legs}")
    period = 1.0 / float(control_rate)
    if dt is None:
        dt = default_dt(legs, control_rate)
    hold = max(1, int(round(period / dt)))
    dt = period / hold
    pk = pack_legs(legs, dt, boundary)
    ns = pk["ns"]
    q0 = np.atleast_2d(np.asarray(starts, dtype=float))
    if q0.shape[1] != ns:
        raise ValueError(f"starts must have {ns} columns, got {q0.shape[1]}")
    q0 = np.ascontiguousarray(q0)
    n = q0.shape[0]
    seeds = np.ascontiguousarray(np.array(seeds, dtype=np.uint64).reshape(-1, 4))
    if seeds.shape[0] * block < n:
        raise ValueError("need one seed per block of paths")
    if time_cap is None:
        caps = np.array([default_time_cap(p) for p in legs])
    else:
        caps = np.broadcast_to(np.asarray(time_cap, dtype=float), (n_legs,)).copy()
    cap_steps = np.maximum(1, np.ceil(caps / dt - 1e-9)).astype(np.int64)
    outcome = np.zeros((n, n_legs), dtype=np.int8)
    time = np.zeros((n, n_legs))
    cost = np.zeros((n, n_legs))
    umax = np.zeros((n, n_legs))
    sat = np.zeros((n, n_legs))
    arrival = np.full((n, n_legs, ns), np.nan)
    final_leg = np.full(n, first_leg, dtype=np.int64)
    n_rec = int(min(record, n))
    cap_rec = RECORD_CAPACITY if n_rec else 0
    rec_states = np.zeros((n_rec, cap_rec, ns))
    rec_inputs = np.zeros((n_rec, cap_rec, pk["m"]))
    rec_t = np.zeros((n_rec, cap_rec))
    rec_leg = np.zeros((n_rec, cap_rec), dtype=np.int64)
    rec_count = np.zeros(n_rec, dtype=np.int64)
    old_threads = numba.get_num_threads()
    if workers is not None:
        numba.set_num_threads(max(1, min(int(workers), numba.config.NUMBA_NUM_THREADS)))
    try:
        K.run_paths(pk["kind"], pk["d"], pk["m"], int(block), seeds, q0, int(first_leg), last,
                    pk["offs"], pk["rot"], pk["scale"], pk["angle"], pk["semi"], pk["expo"],
                    pk["pint"], pk["gmax"], pk["goal_c"], pk["goal_r"], pk["g_lower"],
                    pk["g_spacing"], pk["g_count"], pk["g_periodic"], pk["f_off"],
                    pk["f_ncell"], pk["fields"], pk["lscale"], pk["sigma"], pk["speed"],
                    pk["bound"], bool(controlled), not unbounded, float(dt), hold, cap_steps,
                    pk["shift"], pk["bridge"], outcome, time, cost, umax, sat, arrival,
                    final_leg,
                    rec_states, rec_inputs, rec_t, rec_leg, rec_count,
                    numba.get_num_threads())
    finally:
        numba.set_num_threads(old_threads)
    trajectories = [
        Trajectory(rec_t[i, : rec_count[i]].copy(), rec_states[i, : rec_count[i]].copy(),
                   rec_inputs[i, : rec_count[i]].copy(), rec_leg[i, : rec_count[i]].copy())
        for i in range(n_rec)
    ]
    return SimulationResult(
        outcome=outcome, final_leg=final_leg, time=time, cost=cost, max_input=umax,
        saturated_time=sat, arrival=arrival, dt=float(dt), control_rate=float(control_rate),
        time_cap=caps, first_leg=int(first_leg), last_leg=last,
        seed=seed_info or {"blocks": int(seeds.shape[0])},
        unbounded=bool(unbounded), trajectories=trajectories,
        time_cost=float(time_cost),
    )
