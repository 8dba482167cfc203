r"""``plan --require P``: plan, certify, repair the weakest legs, repeat until P is certified.

The loop (docs/law.md, "Plans designed for success"):

1. route and fit the legs once (:func:`~navtool.planning.pipeline.route_and_fit`), with
   start sets inside the law's margin-shrunk domains; predict every leg's success with a
   small seeded Monte Carlo (:mod:`navtool.planning.predict`) and raise the margin of
   every leg predicted to lose paths before anything is certified;
2. round r = 1 … K: assemble the plan with the current per-leg margins and certify it
   (the end-to-end stream, sequential, stopping at the first block that decides);
   PASS → done;
3. otherwise read the certificate's per-leg failures (exits at the wall, timeouts) and
   raise the margin of every leg that lost paths — δ_i ← min(δ_i^max, max(2δ_i,
   δ_i + σ√T)) — which moves its law's effective wall further from the real one
   (the per-leg loss falls roughly geometrically with δ, docs/law.md);
4. stop when no losing leg can take a larger margin (its domain is too narrow for the
   noise, the hold and the bound): the result is the best plan found and one line
   naming the limiting leg, where it is and why.

Confidence bookkeeping: every round tests a different plan on fresh random streams
(round r uses seed + r − 1), and the loop stops at the first PASS, so a wrong PASS needs
some round's test to err: P[wrong PASS] ≤ Σ_r α_r. Each round's certificate is made at
confidence 1 − α/K (K = ``rounds``, fixed in advance), so the verdict holds at
confidence ≥ 1 − α overall (Bonferroni over the rounds). A FAIL says the *last* plan
misses P at confidence 1 − α/K.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from navtool.core.control import max_margin
from navtool.core.models import DubinsCar

__all__ = ["DEFAULT_ROUNDS", "RoundReport", "RequireResult", "plan_for_requirement",
           "limiting_leg_line"]

#: Rounds of plan → certify → repair at most (the Bonferroni factor of the verdict).
DEFAULT_ROUNDS = 4


@dataclass(frozen=True)
class RoundReport:
    """One round of the loop."""

    round: int
    legs: int
    margins: list[float]
    decision: str
    lower: float
    upper: float
    estimate: float
    paths: int
    seed: int
    raised: list[int]
    seconds: float

    def to_json(self) -> dict:
        """JSON-ready form."""
        return {"round": self.round, "legs": self.legs, "margins": self.margins,
                "decision": self.decision, "lower_bound": self.lower,
                "upper_bound": self.upper, "estimate": self.estimate, "paths": self.paths,
                "seed": self.seed, "raised_legs": self.raised, "seconds": self.seconds}


@dataclass
class RequireResult:
    """The outcome of :func:`plan_for_requirement`."""

    plan: dict
    certificate: object  # navtool.core.certification.Certificate of the last round
    decision: str
    rounds: list[RoundReport] = field(default_factory=list)
    infeasible: str | None = None
    round_confidence: float = 0.95
    ompl_seconds: float = 0.0
    fitting_seconds: float = 0.0
    free_geometry: object | None = None
    predicted: list = field(default_factory=list)

    @property
    def best_lower_bound(self) -> float:
        """The best end-to-end lower bound over the rounds."""
        return max((r.lower for r in self.rounds), default=0.0)

    def selection_json(self, confidence: float, max_rounds: int) -> dict:
        """The bookkeeping to store beside the last round's certificate."""
        return {"rounds": [r.to_json() for r in self.rounds], "max_rounds": max_rounds,
                "per_round_confidence": self.round_confidence,
                "overall_confidence": confidence,
                "rule": "Bonferroni over the rounds: each round certified at 1 - alpha/K "
                        "on fresh streams (seed + round - 1)",
                "predicted": [p.to_json() for p in self.predicted],
                "infeasible": self.infeasible}


def _loss(leg_report) -> tuple[int, int]:
    a = leg_report.from_arrivals
    return a.trials - a.successes, a.trials


def limiting_leg_line(plan: dict, cert, model, control_rate: float, best: float,
                      required: float, confidence: float, exhausted: bool) -> str:
    """One line: the best bound found and the leg that limits it, where and why."""
    losses = [_loss(leg) for leg in cert.legs]
    worst = max(range(len(losses)), key=lambda i: (losses[i][0] / max(losses[i][1], 1),
                                                  losses[i][0]))
    leg = plan["legs"][worst]
    dom = leg["domain"]
    centre = ", ".join(f"{v:.3g}" for v in dom["center"])
    width = 2.0 * min(dom["semi_axes"])
    lost, trials = losses[worst]
    hold_ms = 1000.0 / control_rate
    if isinstance(model, DubinsCar):
        scale = f"v/ω_max = {model.speed / model.input_bound * 1000:.3g} mm"
    else:
        bound = min(model.input_bound, plan["law"].get("input_cap") or math.inf)
        scale = f"σ²/B = {model.sigma ** 2 / bound * 1000:.3g} mm" if math.isfinite(bound) \
            else "unbounded input"
    need = plan["law"]["margin"]
    have = leg["law"]["margin"]
    room = (f"the law needs a margin of {need * 1000:.3g} mm and the leg admits "
            f"{have * 1000:.3g} mm" if exhausted and have < need * (1 - 1e-9) else
            f"margin {have * 1000:.3g} mm, " + ("the most it admits" if exhausted
                                                else "rounds used up"))
    why = (f"domain {width:.3g} m wide for {scale}, σ√T = "
           f"{model.sigma * math.sqrt(1.0 / control_rate) * 1000:.3g} mm and a "
           f"{hold_ms:.3g} ms hold ({room})")
    return (f"requirement {required:g} not reached: best lower bound {best:.4f} at "
            f"confidence {confidence:g}; limiting leg {leg['index']} at ({centre}): "
            f"{lost} of {trials} paths lost; {why}")


def plan_for_requirement(mission, catalog, required: float, confidence: float = 0.95, *,
                         paths: int = 4096, seed: int = 1, rounds: int = DEFAULT_ROUNDS,
                         tables_dir=None, workers: int | None = None,
                         runner_factory: Callable | None = None,
                         composable: bool = False,
                         progress: Callable[[str], None] | None = None,
                         sample_progress: Callable[[int, int], None] | None = None
                         ) -> RequireResult:
    """Plan ``mission`` so that its certified end-to-end success is ≥ ``required``.

    Parameters
    ----------
    mission, catalog
        The validated mission and the table catalog.
    required, confidence
        P and the overall confidence C of the verdict (module notes).
    paths, seed
        Path budget and root seed of each round's certification (round r: seed + r − 1).
    rounds
        K, the most rounds (fixed in advance: it sets each round's confidence).
    tables_dir
        Catalog folder, for placing the plan's tables.
    workers, runner_factory
        Simulation threads, or ``runner_factory(legs) -> runner`` for another engine.
    composable
        Also sample the composable bound in every round.
    progress
        ``callable(message)`` once per stage and round.
    sample_progress
        ``callable(done, total)`` while a round samples.

    Returns
    -------
    RequireResult
    """
    import numpy as np

    from navtool.core.certification import certify
    from navtool.io.plan_file import place_legs
    from navtool.planning.pipeline import assemble_plan, route_and_fit
    from navtool.planning.predict import predict_legs

    if not 0.0 < required < 1.0:
        raise ValueError("required must be strictly between 0 and 1")
    if rounds < 1:
        raise ValueError("rounds must be >= 1")
    say = progress or (lambda _m: None)
    model, rate = mission.vehicle, mission.control_rate
    alpha = 1.0 - confidence
    round_conf = 1.0 - alpha / rounds
    fitted = route_and_fit(mission, catalog, progress=progress)
    space = mission.free_space()
    geom = getattr(space, "geometry", None) if model.spatial_dim == 2 else None
    result = RequireResult(plan={}, certificate=None, decision="UNDECIDED",
                           round_confidence=round_conf, ompl_seconds=fitted.ompl_seconds,
                           fitting_seconds=fitted.fitting_seconds, free_geometry=geom)
    margins: list[float] | None = None
    exhausted = False
    hold_step = 0.0 if isinstance(model, DubinsCar) else model.sigma * math.sqrt(1.0 / rate)

    def raised_margins(cur, lost_by_leg):
        new, raised = list(cur), []
        for i, lost in enumerate(lost_by_leg):
            if lost == 0:
                continue
            shape = fitted.shapes[fitted.fitted_legs[i].shape_index]
            top = max_margin(shape, fitted.fitted_legs[i].transform.scale)
            grown = min(top, max(2.0 * cur[i], cur[i] + hold_step))
            if grown > cur[i] * (1 + 1e-9) + 1e-12:
                new[i] = grown
                raised.append(i + 1)
        return new, raised

    # predict, and raise the margins of the legs predicted to lose paths
    say("predicting every leg's success")
    plan0, _ = assemble_plan(mission, catalog, fitted)
    _, _, legs0 = place_legs(plan0, tables_dir)
    route = fitted.path
    result.predicted = predict_legs(legs0, plan0["start"], np.asarray(route.waypoints),
                                    rate, seed=seed,
                                    route_headings=getattr(route, "headings", None))
    cur0 = [float(leg["law"]["margin"]) for leg in plan0["legs"]]
    new0, raised0 = raised_margins(cur0, [p.trials - p.successes for p in result.predicted])
    if raised0:
        margins = new0
        say(f"predicted losses on legs {', '.join(map(str, raised0))}: margins raised")
    for r in range(1, rounds + 1):
        t0 = time.perf_counter()
        plan, _ = assemble_plan(mission, catalog, fitted, margins=margins)
        _, _, legs = place_legs(plan, tables_dir)
        runner = runner_factory(legs) if runner_factory is not None else None
        cur = [float(leg["law"]["margin"]) for leg in plan["legs"]]
        say(f"round {r}/{rounds}: certifying {len(legs)} legs "
            f"(margins {min(cur) * 1000:.3g}–{max(cur) * 1000:.3g} mm)")
        cert = certify(legs, plan["start"], control_rate=rate, paths=paths, seed=seed + r - 1,
                       confidence=round_conf, require=required, runner=runner,
                       workers=workers, composable=composable, window=max(2, workers or 2),
                       progress=sample_progress)
        raised: list[int] = []
        if cert.decision != "PASS":
            margins, raised = raised_margins(cur, [_loss(leg)[0] for leg in cert.legs])
        result.rounds.append(RoundReport(
            r, len(legs), cur, cert.decision, cert.mission.lower, cert.mission.upper,
            cert.mission.estimate, cert.paths, seed + r - 1, raised,
            time.perf_counter() - t0))
        result.plan, result.certificate, result.decision = plan, cert, cert.decision
        say(f"round {r}/{rounds}: {cert.decision}, success ≥ {cert.mission.lower:.4f} "
            f"({cert.paths} paths)" + (f"; raising the margin of legs "
                                        f"{', '.join(map(str, raised))}" if raised else ""))
        if cert.decision == "PASS":
            break
        if not raised:
            exhausted = any(_loss(leg)[0] > 0 for leg in cert.legs)
            break
    if result.decision != "PASS":
        if result.decision == "UNDECIDED" and not exhausted and not any(
                _loss(leg)[0] > 0 for leg in result.certificate.legs):
            result.infeasible = (f"requirement {required:g} undecided after "
                                 f"{result.certificate.paths} paths with no path lost: "
                                 "give more --paths")
        else:
            result.infeasible = limiting_leg_line(result.plan, result.certificate, model,
                                                  rate, result.best_lower_bound, required,
                                                  round_conf, exhausted)
    return result
