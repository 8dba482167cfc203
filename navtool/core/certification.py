"""What ``navtool certify`` reports: mission success with anytime-valid bounds, per leg detail.

Two statements, each at the stated confidence C = 1 − α (docs/certificate-format.md):

1. **The verdict**, about the mission *from its start*: the end-to-end stream of paths
   (all legs, switched closed loop, saturated law) is one Bernoulli sequence; its
   beta-binomial mixture confidence sequence (:func:`navtool.core.stats.confidence_sequence`)
   gives L_n ≤ P[mission] ≤ U_n simultaneously for every n. With ``require = P`` the
   stream is looked at after every block: PASS as soon as L_n ≥ P, FAIL as soon as
   U_n < P (the mission is then shown to miss P), else on to the budget (UNDECIDED).
   Each wrong verdict has probability ≤ α, however the run is stopped or extended.
2. **The composable bound**, about any hand-over: for every leg i ≥ 2, M_i candidate
   starts on ∂G_{i−1} (:func:`boundary_candidates`; car: × headings) are each sampled
   in their own stream; leg 1 uses the mission start (the end-to-end stream's first
   leg). Every candidate gets its own confidence-sequence lower bound at level
   α/K, K = 1 + Σ M_i (Bonferroni over all candidates, no screening step), so
   Π_i min_j L_ij ≤ Π_i min_j p_i(x_ij) with probability ≥ 1 − α. It covers the
   sampled starts, not every point of ∂G_{i−1}: that is stated in the certificate;
   the closed-loop grid solve (if given) reports how much h varies between a dense ring
   and the candidates, as evidence, not as proof.

Candidate streams keep pace with the end-to-end stream: after b end-to-end blocks
(:data:`~navtool.core.simulate.BLOCK` paths each) every candidate of leg i has
⌈b·BLOCK/(M_i·CANDIDATE_BLOCK)⌉ blocks of :data:`CANDIDATE_BLOCK` paths, so each leg's
candidates together cost about as many leg-paths as the end-to-end stream.

Reproducibility: the root seed's child (0,) is the end-to-end stream, (2, i, j)
candidate j of leg i; block b of a stream is that stream's child b. Results are folded
in block order, so the certificate is the same for any runner (threads, processes,
machines), any window and any chunk size, and a run resumed from its state equals one
longer run.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from navtool.core.models import DubinsCar, car_kappa
from navtool.core.sampling import (
    MISSION_STREAM,
    BlockSpec,
    BlockSummary,
    Runner,
    SimSettings,
    SimTask,
    candidate_stream,
    local_runner,
    split_task,
)
from navtool.core.simulate import BLOCK, default_dt, default_time_cap
from navtool.core.stats import (
    BetaMixture,
    ProportionEstimate,
    composable_bound,
    confidence_sequence,
    histogram_quantiles,
    moments_interval,
    sequence_decision,
)
from navtool.core.tables import PlacedTable, Table

__all__ = [
    "CANDIDATE_BLOCK",
    "Certificate",
    "LegReport",
    "SamplingState",
    "certify",
    "boundary_candidates",
    "dense_boundary",
]

#: Paths per block of a candidate stream.
CANDIDATE_BLOCK = 16

ClosedLoopGrid = Callable[[PlacedTable], "Table | None"]


def _fibonacci_sphere(n: int) -> np.ndarray:
    i = np.arange(n) + 0.5
    z = 1.0 - 2.0 * i / n
    phi = np.pi * (1.0 + 5**0.5) * i
    r = np.sqrt(1.0 - z * z)
    return np.column_stack([r * np.cos(phi), r * np.sin(phi), z])


def boundary_candidates(previous: PlacedTable, n_positions: int | None = None,
                        n_headings: int = 8) -> np.ndarray:
    """Candidate starts on ∂G_{i−1}, the goal sphere of the previous leg (world).

    1-D: the two end points; 2-D: ``n_positions`` (default 16) equally spaced angles;
    3-D: a Fibonacci sphere of ``n_positions`` (default 26) points; car: 8 positions ×
    ``n_headings`` headings.
    """
    centre, radius = previous.goal()
    d = centre.shape[0]
    if d == 1:
        return np.array([[centre[0] - radius], [centre[0] + radius]])
    if d == 3:
        dirs = _fibonacci_sphere(n_positions or 26)
        return centre + radius * dirs
    n = n_positions or (8 if isinstance(previous.model, DubinsCar) else 16)
    ang = 2.0 * np.pi * np.arange(n) / n
    pos = centre + radius * np.column_stack([np.cos(ang), np.sin(ang)])
    if not isinstance(previous.model, DubinsCar):
        return pos
    heads = 2.0 * np.pi * np.arange(n_headings) / n_headings
    return np.array([[p[0], p[1], h] for p in pos for h in heads])


def dense_boundary(previous: PlacedTable) -> np.ndarray:
    """A dense set on ∂G_{i−1} for the grid's evidence: 256 points (car: 64 × 32 headings)."""
    if previous.table.leg.dim == 1:
        return boundary_candidates(previous)
    if previous.table.leg.dim == 3:
        return boundary_candidates(previous, 512)
    if isinstance(previous.model, DubinsCar):
        return boundary_candidates(previous, 64, 32)
    return boundary_candidates(previous, 256)


def _candidate_quota(mission_blocks: int, n_candidates: int) -> int:
    """Blocks each candidate has after ``mission_blocks`` end-to-end blocks."""
    return math.ceil(mission_blocks * BLOCK / (n_candidates * CANDIDATE_BLOCK))


@dataclass
class CandidateCounts:
    """Folded counts of one candidate stream."""

    blocks: int = 0
    trials: int = 0
    success: int = 0
    exits: int = 0
    timeouts: int = 0

    def add(self, s: BlockSummary, leg: int) -> None:
        """Fold one block of this stream."""
        self.blocks += 1
        self.trials += int(s.started[leg])
        self.success += int(s.success[leg])
        self.exits += int(s.exits[leg])
        self.timeouts += int(s.timeouts[leg])

    def to_json(self) -> list[int]:
        """Compact form ``[blocks, trials, success, exits, timeouts]``."""
        return [self.blocks, self.trials, self.success, self.exits, self.timeouts]


@dataclass
class SamplingState:
    """Everything folded so far: what a checkpoint keeps and ``--resume`` continues.

    Attributes
    ----------
    options
        The settings the numbers depend on (seed, step, caps, confidence, require,
        candidates, block sizes, prior); a resumed run must use the same.
    mission_blocks
        End-to-end blocks folded (in order, from block 0).
    mission
        Their folded :class:`~navtool.core.sampling.BlockSummary`.
    decision
        ``"PASS"`` or ``"FAIL"`` once reached (sampling then stops), else ``None``.
    candidates
        Per leg (0-based; leg 0 has none), per candidate, the folded counts.
    """

    options: dict
    mission_blocks: int
    mission: BlockSummary
    decision: str | None
    candidates: list[list[CandidateCounts]]

    def to_json(self) -> dict:
        """JSON-ready form."""
        return {"options": self.options, "mission_blocks": self.mission_blocks,
                "mission": self.mission.to_json(), "decision": self.decision,
                "candidates": [[c.to_json() for c in leg] for leg in self.candidates]}

    @classmethod
    def from_json(cls, data: dict, n_legs: int) -> SamplingState:
        """Inverse of :meth:`to_json`; raises ``ValueError``/``KeyError``/``TypeError``."""
        cands = data["candidates"]
        if not isinstance(cands, list) or len(cands) != n_legs:
            raise ValueError(f"candidates: expected {n_legs} legs")
        parsed = []
        for leg in cands:
            row = []
            for c in leg:
                vals = [int(v) for v in c]
                if len(vals) != 5 or min(vals) < 0 or vals[2] + vals[3] + vals[4] > vals[1]:
                    raise ValueError("candidates: expected [blocks, trials, success, exits, "
                                     "timeouts]")
                row.append(CandidateCounts(*vals))
            parsed.append(row)
        decision = data["decision"]
        if decision not in (None, "PASS", "FAIL"):
            raise ValueError("decision: expected PASS, FAIL or null")
        blocks = int(data["mission_blocks"])
        mission = BlockSummary.from_json(data["mission"], n_legs)
        if blocks < 0 or mission.paths != blocks * BLOCK:
            raise ValueError("mission_blocks: does not match the folded paths")
        if not isinstance(data["options"], dict):
            raise ValueError("options: expected an object")
        return cls(data["options"], blocks, mission, decision, parsed)


@dataclass(frozen=True)
class LegReport:
    """Everything certify reports about one leg."""

    index: int
    table_id: str
    from_arrivals: ProportionEstimate
    exits: int
    timeouts: int
    composable: dict
    cost: dict
    time_to_goal: dict
    max_input: float
    saturated_share: float
    grid: dict | None = None
    kappa: dict | None = None

    def to_json(self) -> dict:
        """JSON-ready form."""
        return {
            "index": self.index,
            "table": self.table_id,
            "success_from_arrivals": self.from_arrivals.to_json(),
            "failures": {"exits": self.exits, "timeouts": self.timeouts},
            "composable": self.composable,
            "control_cost": self.cost,
            "time_to_goal": self.time_to_goal,
            "max_input": self.max_input,
            "saturated_share": self.saturated_share,
            "grid_closed_loop": self.grid,
            "kappa": self.kappa,
        }


@dataclass(frozen=True)
class Certificate:
    """The result of :func:`certify`.

    Attributes
    ----------
    legs
        One :class:`LegReport` per leg.
    mission
        End-to-end success from the start with its confidence-sequence bounds.
    decision
        ``"PASS"``, ``"FAIL"`` or ``"UNDECIDED"`` with ``required``, else ``None``.
    required
        P, if given.
    composable_lower_bound
        Π_i min_j L_ij, or ``None`` when the composable bound was not sampled.
    state
        The folded sampling state (for ``--resume``).
    """

    legs: list[LegReport]
    mission: ProportionEstimate
    decision: str | None
    required: float | None
    composable_lower_bound: float | None
    composable_candidates: int
    mission_time: dict
    state: SamplingState
    settings: dict = field(default_factory=dict)

    @property
    def paths(self) -> int:
        """End-to-end paths used."""
        return self.mission.trials

    def statement(self) -> str:
        """The headline in words."""
        c = self.mission.confidence
        s = (f"mission success ≥ {self.mission.lower:.4f} at confidence {c:g} from this "
             f"start ({self.mission.trials} paths)")
        if self.decision is not None:
            s += f"; requirement {self.required:g}: {self.decision}"
        return s

    def to_json(self) -> dict:
        """JSON-ready form."""
        m = self.mission
        mission = {
            "success": m.to_json(),
            "lower_bound": m.lower,
            "upper_bound": m.upper,
            "confidence": m.confidence,
            "bound_method": "beta-binomial mixture confidence sequence of the end-to-end "
                            "stream (anytime-valid: holds at every look)",
            "required": self.required,
            "decision": self.decision,
            "paths": m.trials,
            "failures": {"exits": int(self.state.mission.exits.sum()),
                         "timeouts": int(self.state.mission.timeouts.sum())},
            "time": self.mission_time,
            "statement": self.statement(),
        }
        composable = None
        if self.composable_lower_bound is not None:
            composable = {
                "lower_bound": self.composable_lower_bound,
                "confidence": m.confidence,
                "candidates": self.composable_candidates,
                "scope": f"over the {self.composable_candidates} sampled starts (the mission "
                         "start and M_i points on every ∂G_{i-1}), not every point of "
                         "∂G_{i-1}",
                "method": "product over legs of the least candidate bound; every candidate "
                          "bounded by its own confidence sequence at level "
                          "alpha/candidates (Bonferroni)",
            }
        return {"mission": mission, "composable": composable,
                "legs": [leg.to_json() for leg in self.legs], "settings": self.settings,
                "state": self.state.to_json()}


def _options(seed, confidence, require, settings: SimSettings, cands, mixture, composable,
             paths) -> dict:
    return {
        "seed": int(seed), "confidence": float(confidence),
        "required": None if require is None else float(require),
        "dt": settings.dt, "control_rate": settings.control_rate,
        "time_caps": list(settings.time_caps), "boundary": settings.boundary,
        "composable": bool(composable),
        "candidates": [[list(map(float, x)) for x in c] for c in cands],
        "block": BLOCK, "candidate_block": CANDIDATE_BLOCK, "prior": mixture.to_json(),
    }


def _fresh_state(options: dict, n_legs: int, cands: list[np.ndarray]) -> SamplingState:
    return SamplingState(options, 0, BlockSummary.empty(n_legs), None,
                         [[CandidateCounts() for _ in c] for c in cands])


def _time_stats(total: float, n: int, hist: dict[int, int]) -> dict:
    q = histogram_quantiles(hist, (0.5, 0.9, 0.99))
    return {"mean": total / n if n else None, "q50": q[0], "q90": q[1], "q99": q[2],
            "paths": int(n), "quantiles": "log-binned, within 0.5 %"}


def certify(legs: Sequence[PlacedTable], start_state, *, control_rate: float, paths: int,
            seed: int, confidence: float = 0.95, require: float | None = None,
            runner: Runner | None = None, workers: int | None = None,
            closed_loop_grid: ClosedLoopGrid | None = None,
            progress: Callable[[int, int], None] | None = None, dt: float | None = None,
            time_cap: float | Sequence[float] | None = None, composable: bool = True,
            n_positions: int | None = None, n_headings: int = 8,
            resume: SamplingState | None = None,
            on_state: Callable[[SamplingState], None] | None = None, window: int = 2,
            mixture: BetaMixture | None = None, chunk: int | None = None) -> Certificate:
    """Certify a plan by closed-loop Monte Carlo (and the grid, if a solver is given).

    Parameters
    ----------
    legs
        The plan's placed tables, in order.
    start_state
        World start state (the centre of G_0).
    control_rate
        Controller rate (zero-order hold).
    paths
        Budget of end-to-end paths, rounded up to whole blocks of
        :data:`~navtool.core.simulate.BLOCK`.
    seed
        Root seed; every stream is a fixed child of ``SeedSequence(seed)``.
    confidence
        C = 1 − α of every bound.
    require
        P: decide PASS/FAIL on the end-to-end confidence sequence, stopping at the first
        block that decides.
    runner
        Executes sampling tasks (default: this process, ``workers`` threads); the
        certificate does not depend on it.
    workers
        Threads of the default runner.
    closed_loop_grid
        ``placed -> Table | None``: the grid's closed-loop success h for a leg.
    progress
        ``callable(done, total)`` in paths (end-to-end and candidate paths).
    dt, time_cap
        Passed to the simulation (defaults :func:`~navtool.core.simulate.default_dt`,
        :func:`~navtool.core.simulate.default_time_cap`).
    composable
        Also sample the candidate starts of the composable bound.
    n_positions, n_headings
        Candidate counts on ∂G_{i−1} (see :func:`boundary_candidates`).
    resume
        A state from an earlier run with the same options: continue it.
    on_state
        Called with the state after every folded round (for checkpoints).
    window
        End-to-end blocks per round (work in flight); the result does not depend on it.
    mixture
        Prior of the confidence sequences (default
        :meth:`~navtool.core.stats.BetaMixture.for_requirement`: centred at ``require``,
        else the default mixture).
    chunk
        Most paths × legs in one task handed to the runner: bigger tasks are cut in
        block order (:func:`~navtool.core.sampling.split_task`) so that many workers
        share a round; ``None`` (default) keeps one task per stream group. The result
        does not depend on it.

    Returns
    -------
    Certificate
    """
    if paths < 1:
        raise ValueError("paths must be >= 1")
    mixture = mixture or BetaMixture.for_requirement(require)
    n_legs = len(legs)
    if dt is None:
        dt = default_dt(legs, control_rate)
    hold = max(1, int(round(1.0 / (control_rate * dt))))
    dt = 1.0 / control_rate / hold
    if time_cap is None:
        caps = tuple(float(default_time_cap(p)) for p in legs)
    else:
        caps = tuple(float(v) for v in np.broadcast_to(np.asarray(time_cap, float), (n_legs,)))
    settings = SimSettings(int(seed), float(control_rate), float(dt), caps)
    x0 = tuple(float(v) for v in np.asarray(start_state, dtype=float).ravel())
    cands: list[np.ndarray] = [np.asarray([x0])]
    for i in range(1, n_legs):
        cands.append(boundary_candidates(legs[i - 1], n_positions, n_headings)
                     if composable else np.zeros((0, len(x0))))
    options = _options(seed, confidence, require, settings, cands, mixture, composable, paths)
    if resume is not None:
        if resume.options != options:
            diff = sorted(k for k in options if resume.options.get(k) != options[k])
            raise ValueError("the state to resume was sampled with other options: "
                             + ", ".join(diff))
        state = resume
    else:
        state = _fresh_state(options, n_legs, cands)
    run = runner or local_runner(legs, workers)
    budget = max(1, math.ceil(paths / BLOCK))
    quota = [0] + [len(c) for c in cands[1:]]

    def candidate_blocks(mission_blocks: int, i: int) -> int:
        return _candidate_quota(mission_blocks, quota[i]) if quota[i] else 0

    total = budget * BLOCK + sum(quota[i] * candidate_blocks(budget, i) * CANDIDATE_BLOCK
                                 for i in range(1, n_legs))

    def done_paths() -> int:
        return state.mission_blocks * BLOCK + sum(
            c.blocks * CANDIDATE_BLOCK for leg in state.candidates[1:] for c in leg)

    if progress is not None:
        progress(done_paths(), total)
    snapshot = state.to_json()
    try:
        while state.decision is None and state.mission_blocks < budget:
            b0 = state.mission_blocks
            b1 = min(budget, b0 + max(1, int(window)))
            tasks = [SimTask(tuple(BlockSpec(MISSION_STREAM, b, x0) for b in range(b0, b1)),
                             BLOCK, 0, n_legs - 1, settings)]
            owners: list[tuple[int, list[tuple[int, int]]]] = []
            for i in range(1, n_legs):
                want = candidate_blocks(b1, i)
                specs, who = [], []
                for j, c in enumerate(state.candidates[i]):
                    for b in range(c.blocks, want):
                        specs.append(BlockSpec(candidate_stream(i, j), b,
                                               tuple(map(float, cands[i][j]))))
                        who.append((j, b))
                if specs:
                    tasks.append(SimTask(tuple(specs), CANDIDATE_BLOCK, i, i, settings))
                    owners.append((i, who))
            # cut big tasks into pieces for many workers; pieces concatenate in order
            jobs = [(t, piece) for t, task in enumerate(tasks)
                    for piece in split_task(task, chunk)]
            finished: dict[int, list[BlockSummary]] = {}
            for k, summaries in run([piece for _, piece in jobs]):
                finished[k] = summaries
                if progress is not None:
                    progress(min(total, done_paths() + sum(jobs[j][1].paths
                                                           for j in finished)), total)
            results: dict[int, list[BlockSummary]] = {t: [] for t in range(len(tasks))}
            for k, (t, _) in enumerate(jobs):
                results[t].extend(finished[k])
            # fold the end-to-end blocks in order, looking after every block
            for s in results[0]:
                state.mission.add(s)
                state.mission_blocks += 1
                if require is not None:
                    d = sequence_decision(state.mission.mission_success, state.mission.paths,
                                          require, confidence, mixture)
                    if d != "CONTINUE":
                        state.decision = d
                        break
            # fold candidate blocks in order, up to the quota of the folded end-to-end blocks
            for t, (i, who) in enumerate(owners, start=1):
                want = candidate_blocks(state.mission_blocks, i)
                for (j, b), s in zip(who, results[t], strict=True):
                    c = state.candidates[i][j]
                    if b == c.blocks and b < want:
                        c.add(s, i)
            snapshot = state.to_json()
            if on_state is not None:
                on_state(state)
            if progress is not None:
                progress(done_paths(), total)
        if progress is not None:
            progress(done_paths(), done_paths())
    except BaseException as exc:  # noqa: B036 — hand the finished blocks to the caller
        kept = SamplingState.from_json(snapshot, n_legs)
        exc.partial_certificate = _report(legs, kept, cands, confidence, require, mixture,
                                          None, settings, paths)
        raise
    return _report(legs, state, cands, confidence, require, mixture, closed_loop_grid,
                   settings, paths)


def _report(legs, state: SamplingState, cands, confidence, require, mixture,
            closed_loop_grid, settings: SimSettings, paths: int) -> Certificate:
    alpha = 1.0 - confidence
    ms = state.mission
    n = ms.paths
    mission = ProportionEstimate.anytime(ms.mission_success, n, confidence,
                                         int(ms.timeouts.sum()), mixture)
    decision = None
    if require is not None:
        decision = state.decision or "UNDECIDED"
    sampled = state.options["composable"]
    n_cand = 1 + sum(len(c) for c in cands[1:]) if sampled else 0
    level = 1.0 - alpha / max(1, n_cand)
    reports = []
    leg_lows = []
    for i, placed in enumerate(legs):
        started = int(ms.started[i])
        ok = int(ms.success[i])
        from_arr = ProportionEstimate.anytime(ok, started, confidence, int(ms.timeouts[i]),
                                              mixture)
        m, lo, up = moments_interval(started, float(ms.cost_sum[i]), float(ms.cost_sq[i]),
                                     confidence)
        cost = {"mean": m, "lower": lo, "upper": up, "interval": "student-t (CLT)",
                "paths": started}
        times = _time_stats(float(ms.time_sum[i]), ok, ms.time_hist[i])
        total_t = float(ms.total_time[i])
        share = float(ms.saturated_time[i] / total_t) if total_t > 0 else 0.0
        comp: dict = {}
        if sampled:
            if i == 0:
                counts = [(ok, started, int(ms.exits[i]), int(ms.timeouts[i]))]
            else:
                counts = [(c.success, c.trials, c.exits, c.timeouts)
                          for c in state.candidates[i]]
            k = np.array([c[0] for c in counts])
            t = np.array([c[1] for c in counts])
            lows, _ = confidence_sequence(k, t, level, mixture)
            lows = np.atleast_1d(lows)
            jw = int(np.argmin(lows))
            leg_lows.append(lows)
            comp = {
                "lower_bound": float(lows[jw]),
                "level_each": level,
                "worst_candidate": jw,
                "worst_state": [float(v) for v in cands[i][jw]],
                "candidates": [{"state": [float(v) for v in cands[i][j]],
                                "successes": int(k[j]), "trials": int(t[j]),
                                "exits": int(counts[j][2]), "timeouts": int(counts[j][3]),
                                "lower_bound": float(lows[j])}
                               for j in range(len(counts))],
                "source": "end-to-end stream, first leg" if i == 0 else
                          f"{len(counts)} candidate streams on the previous goal set",
            }
        grid = None
        if closed_loop_grid is not None:
            h_table = closed_loop_grid(placed)
            if h_table is not None:
                hp = PlacedTable(h_table, placed.transform, placed.model)
                h_c = hp.success(cands[i]) if len(cands[i]) else np.zeros(0)
                dense = (np.asarray([cands[0][0]]) if i == 0
                         else dense_boundary(legs[i - 1]))
                h_d = hp.success(dense)
                grid = {
                    "success_at_start" if i == 0 else "success_min_candidates":
                        float(np.min(h_c)) if h_c.size else None,
                    "success_min_dense": float(np.min(h_d)),
                    "dense_points": int(len(dense)),
                    "success_at_candidates": [float(v) for v in h_c],
                    "table": {k2: v for k2, v in h_table.meta.items()
                              if isinstance(v, (int, float, str, bool))
                              and "seconds" not in k2},
                }
        kappa = None
        if isinstance(placed.model, DubinsCar):
            kappa = {"leg": car_kappa(placed.model.speed, placed.model.sigma,
                                      placed.transform.scale),
                     "table": placed.table.leg.kappa}
        reports.append(LegReport(
            index=i, table_id=placed.table.id, from_arrivals=from_arr,
            exits=int(ms.exits[i]), timeouts=int(ms.timeouts[i]), composable=comp,
            cost=cost, time_to_goal=times, max_input=float(ms.max_input[i]),
            saturated_share=share, grid=grid, kappa=kappa))
    bound = composable_bound(leg_lows) if sampled else None
    mission_time = _time_stats(float("nan"), ms.mission_success, ms.mission_time_hist)
    mission_time.pop("mean")
    out_settings = {
        "seed": settings.seed, "paths_budget": max(1, math.ceil(paths / BLOCK)) * BLOCK,
        "dt": settings.dt, "control_rate": settings.control_rate,
        "confidence": float(confidence), "required": require,
        "time_cap": list(settings.time_caps), "block": BLOCK,
        "candidate_block": CANDIDATE_BLOCK, "boundary": settings.boundary,
        "prior": mixture.to_json(),
        "generator": "xoshiro256** + ziggurat, one stream per block of paths",
    }
    return Certificate(legs=reports, mission=mission, decision=decision, required=require,
                       composable_lower_bound=bound, composable_candidates=n_cand,
                       mission_time=mission_time, state=state, settings=out_settings)
