"""The Python reference of ``navtool_step``: the switching rule and the law, vectorised.

For each state q with current leg i (paper §IV-A; the C code does the same per call):

1. i = N (mission done): status ARRIVED, u = 0;
2. q not finite: FAULT, u = 0, i unchanged;
3. while i < N and ‖q_pos − q_i‖ ≤ εᵢ (closed goal ball Ḡᵢ): i ← i + 1; i = N: ARRIVED;
4. Fᵢ(q) ≥ 1 (q not in the open domain Dᵢ): FAULT, u = 0;
5. otherwise ACTIVE with u = sat(u*), u* = Σ Σᵀ Gᵀ ∇log gᵢ (eq. 5), from
   :meth:`navtool.core.tables.PlacedTable.input`.
"""

from __future__ import annotations

import numpy as np

from navtool.core.tables import PlacedTable

__all__ = ["reference_step", "ACTIVE", "ARRIVED", "FAULT"]

ACTIVE, ARRIVED, FAULT = 0, 1, -1


def reference_step(legs: list[PlacedTable], leg: np.ndarray,
                   q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One controller call for many states at once.

    Parameters
    ----------
    legs
        Placed legs in mission order.
    leg
        Current leg index per state, shape ``(N,)``, in 0..len(legs).
    q
        World states, shape ``(N, n)``.

    Returns
    -------
    status : numpy.ndarray
        ACTIVE (0), ARRIVED (1) or FAULT (−1) per state.
    leg : numpy.ndarray
        Leg index after switching.
    u : numpy.ndarray
        Applied input, shape ``(N, m)`` (0 unless ACTIVE).
    """
    q = np.atleast_2d(np.asarray(q, dtype=np.float64))
    leg = np.array(leg, dtype=np.int64).reshape(-1).copy()
    n_legs = len(legs)
    model = legs[0].model
    d = model.spatial_dim
    m = model.input_dim
    status = np.full(q.shape[0], ACTIVE, dtype=np.int64)
    u = np.zeros((q.shape[0], m))
    finite = np.all(np.isfinite(q), axis=1)
    done = leg >= n_legs
    status[~finite & ~done] = FAULT
    live = finite & ~done
    for i, placed in enumerate(legs):
        at = live & (leg == i)
        if not at.any():
            continue
        centre, radius = placed.goal()
        dist = np.linalg.norm(q[at, :d] - centre, axis=1)
        idx = np.flatnonzero(at)[dist <= radius]
        leg[idx] = i + 1
    status[live & (leg >= n_legs)] = ARRIVED
    for i, placed in enumerate(legs):
        at = np.flatnonzero(live & (leg == i))
        if at.size == 0:
            continue
        inside = placed.domain().level(q[at, :d]) < 1.0
        status[at[~inside]] = FAULT
        ok = at[inside]
        if ok.size:
            u[ok] = placed.input(q[ok])
    return status, leg, u
