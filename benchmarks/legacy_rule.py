"""The certificate rule navtool used before format 2, kept to measure beside the new one.

The previous ``certify`` (until commit 0820775) decided ``--require P`` on the product of
per-leg worst-start bounds: per leg, 16 candidate starts on ∂G_{i−1} (car 64) were
screened with max(64, paths/16) paths each, the 3 lowest were sampled afresh in looks
doubling up to ``paths``, each one-sided Clopper–Pearson bound at level
α/(N·3·K); PASS when Π L_i ≥ P, FAIL when Π U_i < P. An audit showed the screening
does not account for its selection (the bound missed the worst candidate's true value
far more often than α) and that FAIL does not follow from Π U_i < P; the benchmark runs
it only to compare paths and seconds with the rule that replaced it, on the same plan
and seed. Not used by navtool itself.
"""

from __future__ import annotations

import numpy as np
from scipy import stats as st

from navtool.core.certification import boundary_candidates
from navtool.core.simulate import BLOCK, default_dt, simulate


def _looks(max_trials: int, n_looks: int, quantum: int) -> list[int]:
    out: list[int] = []
    for k in range(1, n_looks + 1):
        n = max_trials * 2.0 ** (k - n_looks)
        n = int(min(max_trials, max(quantum, np.ceil(n / quantum) * quantum)))
        if not out or n > out[-1]:
            out.append(n)
    out[-1] = max_trials
    return out


def _cp_lower(k, n, conf):
    k = np.asarray(k, float)
    return np.where(k <= 0, 0.0, st.beta.ppf(1 - conf, k, n - k + 1.0))


def _cp_upper(k, n, conf):
    k = np.asarray(k, float)
    return np.where(k >= n, 1.0, st.beta.ppf(conf, k + 1.0, n - k))


def legacy_certify(legs, start, *, control_rate, paths, seed, confidence, require,
                   worst_few=3, looks=5) -> dict:
    """Decision, paths simulated and the product bound of the previous rule."""
    n_legs = len(legs)
    alpha = 1.0 - confidence
    dt = default_dt(legs, control_rate)
    x0 = np.asarray(start, dtype=float).ravel()
    root = np.random.SeedSequence(seed)

    def child(*key):
        return np.random.SeedSequence(root.entropy, spawn_key=(*root.spawn_key, *key))

    n_screen = max(64, paths // 16)
    schedule = _looks(paths, looks, BLOCK)
    cands = [x0[None, :]] + [boundary_candidates(legs[i - 1]) for i in range(1, n_legs)]
    used = 0
    selected = []
    for i, c in enumerate(cands):
        if len(c) <= worst_few:
            selected.append(np.arange(len(c)))
            continue
        res = simulate(legs, np.repeat(c, n_screen, axis=0), seed=child(1, i), first_leg=i,
                       last_leg=i, control_rate=control_rate, dt=dt)
        used += len(c) * n_screen
        ok = (res.outcome[:, i] == 1).reshape(len(c), n_screen).mean(axis=1)
        selected.append(np.sort(np.argsort(ok, kind="stable")[:worst_few]))
    level = 1.0 - alpha / n_legs / (max(len(s) for s in selected) * len(schedule))
    k_ok = [np.zeros(len(s), dtype=np.int64) for s in selected]
    n_done = 0
    decision = "UNDECIDED"
    bound = 0.0
    for n_k in schedule:
        add = n_k - n_done
        for i in range(n_legs):
            for jj, j in enumerate(selected[i]):
                res = simulate(legs, np.repeat(cands[i][j][None, :], add, axis=0),
                               seed=child(2, i, int(j)), first_leg=i, last_leg=i,
                               first_path=n_done, control_rate=control_rate, dt=dt)
                used += add
                k_ok[i][jj] += int(np.count_nonzero(res.outcome[:, i] == 1))
        n_done = n_k
        lows = [float(np.min(_cp_lower(k_ok[i], n_done, level))) for i in range(n_legs)]
        ups = [float(np.min(_cp_upper(k_ok[i], n_done, level))) for i in range(n_legs)]
        bound = float(np.prod(lows))
        if bound >= require:
            decision = "PASS"
            break
        if float(np.prod(ups)) < require:
            decision = "FAIL"
            break
    e2e = simulate(legs, np.repeat(x0[None, :], n_done, axis=0), seed=child(0),
                   control_rate=control_rate, dt=dt)
    used += n_done
    return {"decision": decision, "paths_used": used, "product_bound": bound,
            "end_to_end": float(np.mean(e2e.success()))}
