"""The planning loop: route → legs → domains → law tables → plan, and ``plan --require``.

Application layer (no terminal, no click), used by ``navtool plan``, the API, the tests
and the benchmarks:

* :mod:`navtool.planning.pipeline` — one plan of a mission (:func:`plan_mission`);
* :mod:`navtool.planning.require` — plans designed to meet a required success: plan,
  certify, repair the weakest legs, repeat (:func:`plan_for_requirement`).
"""

from navtool.planning.pipeline import (
    PlanResult,
    law_spec,
    leg_laws,
    plan_mission,
    start_margin,
)
from navtool.planning.require import RequireResult, plan_for_requirement

__all__ = ["PlanResult", "RequireResult", "law_spec", "leg_laws", "plan_mission",
           "plan_for_requirement", "start_margin"]
