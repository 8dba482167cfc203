"""Reproduce the paper's §V side by side: ``make paper`` → docs/paper-results.md.

Runs the experiments of :mod:`navtool.paper` (§V.A particle, §V.B optimality gap,
§V.C stochastic car, the 3-D solve cost), draws ``figures/paper-*.png`` and rewrites
the generated part of ``paper-results.md`` (between the BEGIN/END GENERATED markers;
the hand-written text around them is kept). ``--quick`` is the reduced run (a couple
of minutes); ``--out DIR`` writes there instead of docs/.
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from navtool import __version__, paper  # noqa: E402
from navtool.io.atomic import atomic_write_text  # noqa: E402

BEGIN = "<!-- BEGIN GENERATED (scripts/reproduce_paper.py) -->"
END = "<!-- END GENERATED -->"

FULL = {"particle_paths": 4096, "gap_paths": 2048, "car_paths": 2048,
        "cells_3d": (48, 96), "disk_cells": 256}
QUICK = {"particle_paths": 512, "gap_paths": 256, "car_paths": 256,
         "cells_3d": (48, 64), "disk_cells": 128}

HEADER = """# navtool against the paper (§V), side by side

This page is produced by `make paper` (`scripts/reproduce_paper.py`; `--quick` for the
reduced run). Everything between the GENERATED markers is rewritten by the script;
the text outside them is written by hand. Every Monte Carlo number carries its 95 %
interval (Student-t for means of costs and times, exact Clopper–Pearson for
proportions) and the seed of its run. The paper's numbers were measured on the
authors' machine and are quoted, not re-run: timings are only comparable as orders
of magnitude.

"""

DIFFERENCES = """## Where navtool differs from the paper and why

* **§V.A is an exit-time problem here, a finite-horizon one in [9].** The paper already
  says so: the problem of van den Broek et al. is to start at 1 and cross 1 again at
  T = 10 s with a terminal penalty, ours is to reach G = [0.9, 1.1] from D = (0, 4)
  with certainty at minimum ∫u²/(2σ²) dt. The numbers are therefore not the same
  quantity; what is comparable is the cost of *computing* a law: the paper's 17.32 s
  against ~5000 s for the path-integral method, and here the grid solve against this
  project's own Feynman–Kac estimator at the same accuracy.
* **The paper's start X₀ = 1 lies inside G**, where the exit-time problem is empty
  (cost 0 at once). We report the cost from several starts on both sides of G
  instead, against the exact value −log g(x₀) with g linear on each side of G.
* **The paper solved (7) by Feynman–Kac Monte Carlo; navtool solves it on a grid**
  (monotone Shortley–Weller discretisation, exact tridiagonal solve in 1-D, AMG in
  2-D/3-D) and keeps Feynman–Kac as the independent check and baseline.
* **Fig. 2 has no numbers in the paper**, so §V.B uses our own workspace
  (missions/two_disks.toml: a 10 m room, two disks; σ and the bound are in that
  file and in the table above) and our own
  planner (OMPL RRT* + maximal superellipse domains from the catalog) instead of the
  receding-horizon waypoints of [25]. The paper's 6.2 is one sample path and its
  5.9 ± 0.9 is over 50 paths; ours are means over thousands of paths with intervals.
  The "disk of the same radius" is, for a square room, taken as the disk
  circumscribing it (radius 7.07 m): the inscribed disk (5 m) does not hold the start
  and the goal, which lie 5.66 m from the centre.
* **The optimality gap comes out much larger than the paper's 6.2 vs 5.9.** The cost
  of waypoint navigation adds over the legs, and each leg pays −log g at its start:
  with the catalog's goal balls (a few per cent of the domain's length) and domains
  that must stay clear of the disks and the walls, that is about 3 per leg, and the
  planner cuts the route into many legs. The paper's Fig. 2 plan used a few wide
  domains and reports a single sample path. The direction of the time comparison is
  the paper's: the waypoints funnel the robot to the goal several times faster.
* **Both §V.B laws are simulated unbounded and re-evaluated at every Euler step** (a
  stand-in for the continuous-time law, as in the paper's comparison). The
  discrete-time law still loses a small fraction of paths at ∂D (the drift σ²/d that
  keeps the continuous process inside cannot act between steps); these losses are
  reported, and costs are given over the successful paths and over all paths.
* **The car uses a κ family of tables** (κ = v/(σ²ℓ), docs/design.md §3): scaling a car
  table changes the ratio of drift to diffusion, so a table solved once cannot be
  scaled freely as the paper's §V.C suggests. navtool's law therefore solves each leg's
  own table at its κ (in the domain shrunk by the law's margin, docs/law.md); the
  paper's law in the table reads the catalog table at the nearest κ. The car runs with
  a bounded turn rate and a 20 Hz zero-order hold, the paper's robot with motor gains
  we do not have.
* **The corridor mission end to end.** With the paper's law at the nearest κ the
  product over the 11 legs stays near one half (0.42–0.48); navtool's law (a margin of
  two turning radii plus one hold, capped per leg, tables at each leg's κ) on a route
  centred in the corridor succeeds in about 0.98 of the paths at
  ω_max = 0.5 rad/s (the table; docs/car.md separates the
  causes one by one). The paper reports no success rate for §V.C.
* **Bounded inputs.** The mission files bound the inputs (a norm bound on u for the
  integrator, |ω| ≤ ω_max for the car); the optimality-gap comparison is unbounded
  as in the paper, the car experiment is bounded and varies the bound. For the
  integrator the cost −log g does not depend on σ; the times scale as 1/σ².
* **"Up to six states".** navtool ships tables for 1-, 2- and 3-D integrators and the
  3-state car. A 4–6-state model is not built in: the grid grows as N^d (at 48 cells
  per axis a 6-D grid would hold 10¹⁰ nodes), so such models would need the paper's
  pointwise Feynman–Kac evaluation or a sparse/low-rank solver. The measured cost of
  the 3-D solve is in the table above.

"""


def _rel(path: str) -> str:
    """A path relative to the repository when it is inside it."""
    try:
        return str(Path(path).resolve().relative_to(ROOT))
    except ValueError:
        return str(path)


def fmt(x: float | None, digits: int = 3) -> str:
    """A number to ``digits`` significant figures ("–" for None/NaN)."""
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "–"
    return f"{x:.{digits}g}"


def mean_str(m: dict, digits: int = 3) -> str:
    """'mean [lower, upper]'."""
    return f"{fmt(m['mean'], digits)} [{fmt(m['lower'], digits)}, {fmt(m['upper'], digits)}]"


def prop_str(p: dict) -> str:
    """'k/n = est [lower, upper]'."""
    return (f"{p['successes']}/{p['trials']} = {p['estimate']:.4f} "
            f"[{p['lower']:.4f}, {p['upper']:.4f}]")


# ------------------------------------------------------------------ figures


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def fig_particle(res: dict, path: Path) -> None:
    """g, u* and the cost identity of §V.A."""
    from navtool.core.models import SingleIntegrator
    from navtool.core.pde_integrator import solve_integrator
    from navtool.core.tables import PlacedTable

    plt = _plt()
    tab = solve_integrator(paper.particle_leg(), res["solve"]["cells"])
    placed = PlacedTable(tab, paper.particle_transform(),
                         SingleIntegrator(1, math.sqrt(paper.PARTICLE_SIGMA2)))
    x = np.linspace(0.005, 3.995, 800)
    fig, ax = plt.subplots(1, 3, figsize=(15, 4))
    ax[0].plot(x, paper.particle_exact_g(x), "k-", lw=2, label="exact g")
    ax[0].plot(x, placed.success(x[:, None]), "r--", label="grid table")
    ax[0].set_xlabel("x")
    ax[0].set_title("success function g (eq. 7–8)")
    ax[0].legend()
    xo = np.where((x < 0.9) | (x > 1.1), x, np.nan)
    ax[1].semilogy(xo, np.abs(paper.particle_exact_input(xo)), "k-", lw=2,
                   label="exact |u*| = σ²|g'|/g")
    ax[1].semilogy(xo, np.abs(placed.optimal_input(x[:, None])[:, 0]) + 0 * xo, "r--",
                   label="table")
    ax[1].set_xlabel("x")
    ax[1].set_title("optimal law (eq. 5)")
    ax[1].legend()
    xs = np.array([r["x0"] for r in res["starts"]])
    ax[2].plot(x, -np.log(np.clip(paper.particle_exact_g(x), 1e-12, 1)), "k-",
               label="−log g (exact)")
    m = np.array([r["cost"]["mean"] for r in res["starts"]])
    lo = np.array([r["cost"]["lower"] for r in res["starts"]])
    hi = np.array([r["cost"]["upper"] for r in res["starts"]])
    ax[2].errorbar(xs, m, yerr=[m - lo, hi - m], fmt="ro", capsize=4,
                   label="Monte Carlo cost (95 %)")
    ax[2].set_ylim(0, 4)
    ax[2].set_xlabel("x₀")
    ax[2].set_title("expected cost of the unbounded law")
    ax[2].legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def fig_gap(res: dict, fig2: Path, fig3: Path) -> None:
    """Fig. 2 (plan, a sample path, the disk) and Fig. 3 (input histories)."""
    from navtool.io.pictures import draw_plan

    plt = _plt()
    rec = res["records"]
    tw, tg = rec["waypoint"], rec["global"]
    draw_plan(rec["plan"], fig2, rec["free_geometry"],
              [tw.states] if tw is not None else None,
              title=f"two disks: {len(rec['plan']['legs'])} legs, "
                    f"representative path (cost {res['waypoint']['representative']['cost']:.2f})")
    fig, ax = plt.subplots(1, 2, figsize=(14, 4.5), sharey=True)
    for a, tr, name in ((ax[0], tw, "(a) waypoint navigation"),
                        (ax[1], tg, "(b) globally optimal, one obstacle-free disk")):
        if tr is None:
            continue
        for j in range(tr.inputs.shape[1]):
            a.plot(tr.t, tr.inputs[:, j], lw=0.7, label=f"u{j + 1}")
        cost = res["waypoint" if a is ax[0] else "global"]["representative"]["cost"]
        a.set_title(f"{name}: cost {cost:.2f}, {tr.t[-1]:.0f} s")
        a.set_xlabel("time [s]")
        a.legend()
    ax[0].set_ylabel("input [m/s]")
    lim = max(abs(x) for tr in (tw, tg) if tr is not None for x in
              (np.percentile(tr.inputs, 0.5), np.percentile(tr.inputs, 99.5)))
    ax[0].set_ylim(-1.1 * lim, 1.1 * lim)
    fig.suptitle("input histories of a representative path (paper Fig. 3)")
    fig.tight_layout()
    fig.savefig(fig3, dpi=110)
    plt.close(fig)
    # the disk and the global path on the same axes as Fig. 2
    fig, a = plt.subplots(figsize=(6, 6))
    c, r = rec["disk"]
    t = np.linspace(0, 2 * np.pi, 200)
    a.plot(c[0] + r * np.cos(t), c[1] + r * np.sin(t), "r--", label="disk D")
    a.plot([0, 10, 10, 0, 0], [0, 0, 10, 10, 0], "k-", lw=0.8, label="room")
    if tg is not None:
        a.plot(tg.states[:, 0], tg.states[:, 1], lw=0.6)
    a.set_aspect("equal")
    a.legend()
    a.set_title("globally optimal law, obstacle-free disk")
    fig.savefig(fig2.with_name("paper-fig2-global.png"), dpi=110)
    plt.close(fig)


def fig_car(res: dict, fig5: Path, fig6: Path, fig_bounds: Path) -> None:
    """Fig. 5 (simulated paths), Fig. 6 (a path and its input) and the bound sweep."""
    from navtool.io.pictures import draw_plan

    plt = _plt()
    rec = res["records"]
    paths = rec["paths"]
    draw_plan(rec["plan"], fig5, rec["free_geometry"], [p.states for p in paths],
              title=f"stochastic car, {len(paths)} simulated paths, "
                    f"ω_max = {rec['omega_max']:g} rad/s (paper Fig. 5 left)")
    rep = paths[rec["representative"]]
    fig, ax = plt.subplots(1, 2, figsize=(14, 4.5), gridspec_kw={"width_ratios": [1.6, 1]})
    ax[0].plot(rep.states[:, 0], rep.states[:, 1], "b-", lw=0.8)
    w = np.asarray(rec["plan"]["waypoints"])
    ax[0].plot(w[:, 0], w[:, 1], "k*")
    for leg in rec["plan"]["legs"]:
        from navtool.core.superellipse import Superellipse

        d = leg["domain"]
        b = Superellipse.make(d["center"], d["semi_axes"], d["exponent"],
                              angle=d.get("angle", 0.0)).boundary(200)
        ax[0].plot(*np.vstack([b, b[:1]]).T, "r--", lw=0.6)
    ax[0].set_aspect("equal")
    ax[0].set_title("one path along the waypoints (paper Fig. 6 left)")
    ax[1].plot(rep.t, rep.inputs[:, 0], lw=0.7)
    ax[1].axhline(rec["omega_max"], color="k", ls=":")
    ax[1].axhline(-rec["omega_max"], color="k", ls=":")
    ax[1].set_xlabel("time [s]")
    ax[1].set_ylabel("ω [rad/s]")
    ax[1].set_title("turn-rate input (paper Fig. 6 right)")
    fig.tight_layout()
    fig.savefig(fig6, dpi=110)
    plt.close(fig)
    fig, ax = plt.subplots(1, 2, figsize=(11, 4))
    for law in ("navtool", "paper"):
        rows = [r for r in res["rows"] if r.get("law", "paper") == law]
        if not rows:
            continue
        wv = [r["omega_max"] for r in rows]
        label = "navtool's law (margin, own κ)" if law == "navtool" else \
            "paper's law (nearest κ)"
        est = np.array([r["success"]["estimate"] for r in rows])
        ax[0].errorbar(wv, est, yerr=[est - [r["success"]["lower"] for r in rows],
                                      np.array([r["success"]["upper"] for r in rows]) - est],
                       fmt="o-", capsize=4, label=label)
        eff = np.array([r["effort"]["mean"] for r in rows])
        ax[1].errorbar(wv, eff, yerr=[eff - [r["effort"]["lower"] for r in rows],
                                      np.array([r["effort"]["upper"] for r in rows]) - eff],
                       fmt="o-", capsize=4, label=label)
    ax[0].legend()
    ax[0].set_xscale("log", base=2)
    ax[0].set_xlabel("ω_max [rad/s]")
    ax[0].set_ylabel("mission success")
    ax[1].set_xscale("log", base=2)
    ax[1].set_xlabel("ω_max [rad/s]")
    ax[1].set_ylabel("effort ∫ω²/(2σ²) dt (successful paths)")
    fig.tight_layout()
    fig.savefig(fig_bounds, dpi=110)
    plt.close(fig)


# ------------------------------------------------------------------ report


def section_particle(r: dict) -> list[str]:
    """Markdown for §V.A."""
    s = r["solve"]
    fk = r["feynman_kac"]
    out = ["## §V.A Particle in half space (σ² = 10, D = (0, 4), G = [0.9, 1.1])", ""]
    out += [f"Grid solve: {s['cells']} cells, {s['solver']}, {s['unknowns']} unknowns; "
            f"max |g − g_exact| = {s['g_max_abs_error']:.1e} (the scheme is exact for "
            f"piecewise-linear g); max relative error of u* on x ∈ [0.1, 3.9] \\ G = "
            f"{s['u_max_rel_error']:.1e} (multilinear interpolation of σ²/d next to ∂D)."]
    if "catalog_table" in r:
        c = r["catalog_table"]
        out += [f"The shipped table {c['id']} placed at scale 2: max |g − g_exact| = "
                f"{c['g_max_abs_error']:.1e}, u* relative error {c['u_max_rel_error']:.1e}."]
    sim = r["simulation"]
    out += ["", f"Cost of the unbounded law u* = σ² g'/g from several starts "
            f"({sim['paths_per_start']} paths each, dt = {sim['dt']:g} s with the law "
            f"re-evaluated every step, seed {sim['seed']}, table: {sim['table']}):", "",
            "| x₀ | exact −log g(x₀) | Monte Carlo mean cost [95 %] | reached G [95 %] | "
            "mean time to G [s] |", "|---|---|---|---|---|"]
    for row in r["starts"]:
        out.append(f"| {row['x0']:g} | {row['expected_cost']:.4f} | {mean_str(row['cost'], 4)}"
                   f" | {prop_str(row['success'])} | {mean_str(row['time'], 3)} |")
    out += ["", "| time to compute the law | navtool (this machine) | paper (authors' "
            "machine) |", "|---|---|---|",
            f"| exit-time solution | grid solve {s['seconds'] * 1e3:.2f} ms (all of g on "
            f"{s['cells']} cells, error {s['g_max_abs_error']:.0e}) | 17.32 s |",
            f"| Feynman–Kac at one point to ±{fk['half_width']:.4f} (95 %) | "
            f"{fk['seconds']:.2f} s ({fk['paths']} paths, canonical dt {fk['dt_canonical']:g}, "
            f"seed {fk['seed']}): g({fk['x0']:g}) = {prop_str(fk['estimate'])}, exact "
            f"{fk['g_exact']:.4f} | – |",
            "| path-integral method of [9] | – | ~5000 s |", "",
            f"Ratio Feynman–Kac / grid, same process, same run: **{r['speedup']:.0f}×** "
            f"(and the grid gives g at every node, Feynman–Kac at one point). The "
            f"paper's ratio path-integral / exit-time was ~5000/17.32 ≈ 290×.", ""]
    return out


def section_gap(r: dict) -> list[str]:
    """Markdown for §V.B."""
    w, g = r["waypoint"], r["global"]
    d = g["disk"]
    out = ["## §V.B Optimality gap (2-D single integrator, two disks; Figs. 2–3)", "",
           f"Mission {_rel(r['mission'])}: σ = {r['sigma']} m/√s, {r['plan']['legs']} legs "
           f"(tables {', '.join(r['plan']['tables'])}), planned in "
           f"{r['plan']['ompl_seconds']:.1f} s (OMPL) + {r['plan']['fitting_seconds']:.1f} s "
           f"(domains). Globally optimal law: one obstacle-free disk, centre "
           f"({d['center'][0]:g}, {d['center'][1]:g}), radius {d['radius']:.3f} m (the disk "
           f"circumscribing the room; it holds the start and the goal), goal ball = the "
           f"mission's goal; solved with solve_integrator at {d['cells']} cells in "
           f"{d['solve_seconds']:.2f} s ({d['solver']}, error estimate "
           f"{fmt(d['error_estimate'], 2)}). Both laws unbounded, re-evaluated every "
           f"step; {r['paths']} paths each (seeds {r['seed']} and {g['seed']}).", "",
           "| | navtool: waypoints | navtool: global (disk) | paper: waypoints | "
           "paper: global |", "|---|---|---|---|---|",
           f"| cost ∫½uᵀ(ΣΣᵀ)⁻¹u dt, successful paths [95 %] | {mean_str(w['cost'])} | "
           f"{mean_str(g['cost'])} | 6.2 (one path) | 5.9 ± 0.9 (50 paths) |",
           f"| cost, all paths | {mean_str(w['cost_all_paths'])} | "
           f"{mean_str(g['cost_all_paths'])} | | |",
           f"| expected cost −log g at the start | {w['planned_expected_cost']:.3f} (sum "
           f"over legs, planned) | {g['expected_cost']:.3f} | | |",
           f"| time to converge [s] | {mean_str(w['time'])} | {mean_str(g['time'])} | "
           f"≈ ⅓ of global | |",
           f"| reached the goal | {prop_str(w['success'])} | {prop_str(g['success'])} | | |",
           f"| representative path (Fig. 3) | cost {w['representative']['cost']:.2f}, "
           f"{w['representative']['time']:.1f} s | cost {g['representative']['cost']:.2f}, "
           f"{g['representative']['time']:.1f} s | | |", "",
           f"Ratio of mean costs waypoint/global: "
           f"{w['cost']['mean'] / g['cost']['mean']:.2f}; ratio of times: "
           f"{w['time']['mean'] / g['time']['mean']:.2f} (paper: costs 6.2/5.9 ≈ 1.05, "
           f"time ≈ 1/3).", "",
           "Per-leg check of the identity E[cost_i] = −log g_i(q(t_{i−1})) (the unbounded "
           "law's expected cost from its actual start on ∂G_{i−1}):", "",
           "| leg | table | started | reached G_i | mean cost | mean −log g_i(start) | "
           "mean difference [95 %] |", "|---|---|---|---|---|---|---|"]
    for row in r["legs"]:
        out.append(f"| {row['leg']} | {row['table']} | {row['started']} | "
                   f"{prop_str(row['success'])} | {fmt(row['cost']['mean'])} | "
                   f"{fmt(row['expected_cost']['mean'])} | "
                   f"{mean_str(row['cost_minus_expected'])} |")
    out += ["", "![Fig. 2](figures/paper-fig2-waypoints.png)",
            "![Fig. 2, global](figures/paper-fig2-global.png)",
            "![Fig. 3](figures/paper-fig3-inputs.png)", ""]
    return out


def section_car(r: dict | str) -> list[str]:
    """Markdown for §V.C."""
    out = ["## §V.C Stochastic car (v = 0.02 m/s, Σ = 0.25; Figs. 4–6)", ""]
    if isinstance(r, str):
        return out + [f"**{r}.**", ""]
    kap = ", ".join(f"leg {leg['leg']}: {leg['table']} (κ_leg {fmt(leg['kappa_leg'])}, "
                    f"κ_table {fmt(leg['kappa_table'])})" for leg in r["legs"])
    out += [f"Mission {_rel(r['mission'])} ({len(r['legs'])} legs: {kap}); at "
            f"{r['control_rate']:g} Hz with each bound, two laws: navtool's (each leg's "
            "law table at its own κ, in the domain shrunk by the plan's margin; "
            "docs/law.md, docs/car.md) and the paper's (the catalog table at the nearest "
            f"κ, no margin); {r['paths']} paths per law and bound from the mission start, "
            f"seed {r['seed']}.", "",
            "| law | ω_max [rad/s] | mission success [95 %] | effort ∫ω²/(2σ²) dt "
            "(successful) | time [s] | time saturated | weakest leg (reached/started) |",
            "|---|---|---|---|---|---|---|"]
    for row in r["rows"]:
        legs = [(c["success"] / c["started"], i + 1, c) for i, c in enumerate(row["legs"])
                if c["started"]]
        worst = min(legs, key=lambda t: t[0]) if legs else None
        weak = (f"leg {worst[1]}: {worst[2]['success']}/{worst[2]['started']}"
                if worst else "–")
        out.append(f"| {row.get('law', 'paper')} | {row['omega_max']:g} | "
                   f"{prop_str(row['success'])} | "
                   f"{mean_str(row['effort'])} | {mean_str(row['time'])} | "
                   f"{mean_str(row['saturated_fraction'], 2)} | {weak} |")
    out += ["", "The paper gives no numbers for §V.C (its evidence is the pictures and "
            "the experiment on the robot).", "",
            "![Fig. 5](figures/paper-fig5-car-paths.png)",
            "![Fig. 6](figures/paper-fig6-car-path.png)",
            "![bounds](figures/paper-car-bounds.png)", ""]
    return out


def section_dims(r: dict) -> list[str]:
    """Markdown for the higher-dimension row."""
    out = ["## \"Systems with up to six states\" (§I, §VI)", "",
           f"What navtool solves today: 1-, 2- and 3-D single integrators and the 3-state "
           f"car (x, y, θ). Cost of one 3-D table ({r['table']}: unit ball, goal ball "
           f"r = {r['leg']['goal_radius']:g} at x = {r['leg']['goal_center'][0]:g}) "
           f"on this machine:", "",
           "| cells on x | grid | unknowns | seconds (with Richardson solve) | peak memory "
           "(tracemalloc) | solver | error estimate | table size (float32) |",
           "|---|---|---|---|---|---|---|---|"]
    for row in r["rows"]:
        out.append(f"| {row['cells']} | {'×'.join(str(c + 1) for c in row['cells_per_axis'])}"
                   f" nodes | {row['unknowns']:,} | {row['seconds']:.1f} | "
                   f"{row['peak_mib']:.0f} MiB | {row['solver']} ({row['iterations']} it) | "
                   f"{fmt(row['error_estimate'], 2)} | "
                   f"{row['table_bytes_float32'] / 2**20:.1f} MiB |")
    out += ["", "The first row is the shipped resolution. No 4–6-state model is built in "
            "(see the differences section).", ""]
    return out


def write_report(out_dir: Path, results: dict, quick: bool, seconds: float) -> Path:
    """Rewrite the generated part of paper-results.md."""
    path = out_dir / "paper-results.md"
    lines = [BEGIN, "",
             f"Run: {'quick (--quick)' if quick else 'full'}, navtool {__version__}, "
             f"Python {platform.python_version()}, "
             f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, "
             f"{seconds:.0f} s in all.", ""]
    lines += section_particle(results["particle"])
    lines += ["![§V.A](figures/paper-particle.png)", ""]
    lines += section_gap(results["gap"])
    lines += section_car(results["car"])
    lines += section_dims(results["dims"])
    lines += [END]
    body = "\n".join(lines) + "\n"
    if path.is_file():
        old = path.read_text(encoding="utf-8")
        if BEGIN in old and END in old:
            head, rest = old.split(BEGIN, 1)
            tail = rest.split(END, 1)[1]
            text = head + body.rstrip("\n") + tail
        else:
            text = HEADER + body + "\n" + DIFFERENCES
    else:
        text = HEADER + body + "\n" + DIFFERENCES
    atomic_write_text(path, text)
    return path


def car_tables_present(tables_dir: Path | None = None) -> bool:
    """True when the catalog has car (dubins) tables."""
    from navtool.io.catalog_file import Catalog

    return any(e.leg.model == "dubins" for e in Catalog.open(tables_dir).entries)


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="reduced run (a couple of minutes)")
    ap.add_argument("--out", type=Path, default=ROOT / "docs",
                    help="folder for paper-results.md and figures/ (default docs/)")
    ap.add_argument("--seed", type=int, default=1, help="root seed of every run")
    ap.add_argument("--json", type=Path, default=None, help="also dump the raw results here")
    args = ap.parse_args(argv)
    cfg = QUICK if args.quick else FULL
    figs = args.out / "figures"
    figs.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()

    def say(msg: str) -> None:
        print(f"[{time.perf_counter() - t_start:6.1f} s] {msg}", flush=True)

    from navtool.io.catalog_file import Catalog

    catalog = Catalog.open()
    results: dict = {}
    say("§V.A particle in half space")
    results["particle"] = paper.particle_half_space(
        n_paths=cfg["particle_paths"], seed=args.seed,
        catalog_table=catalog.load("si1-c0p5-e0p05"))
    fig_particle(results["particle"], figs / "paper-particle.png")
    say("§V.B optimality gap")
    results["gap"] = paper.optimality_gap(ROOT / "missions/two_disks.toml",
                                          n_paths=cfg["gap_paths"], seed=args.seed,
                                          disk_cells=cfg["disk_cells"])
    fig_gap(results["gap"], figs / "paper-fig2-waypoints.png", figs / "paper-fig3-inputs.png")
    say("§V.C stochastic car")
    if car_tables_present():
        results["car"] = paper.stochastic_car(ROOT / "missions/car_corridor.toml",
                                              n_paths=cfg["car_paths"], seed=args.seed)
        fig_car(results["car"], figs / "paper-fig5-car-paths.png",
                figs / "paper-fig6-car-path.png", figs / "paper-car-bounds.png")
    else:
        results["car"] = "car tables missing (tables/catalog.json has no dubins entries)"
    say("3-D solve cost")
    results["dims"] = paper.higher_dimensions(cells=cfg["cells_3d"])
    path = write_report(args.out, results, args.quick, time.perf_counter() - t_start)
    if args.json is not None:
        clean = {k: ({kk: vv for kk, vv in v.items() if kk != "records"}
                     if isinstance(v, dict) else v) for k, v in results.items()}
        args.json.write_text(json.dumps(clean, indent=1, default=str), encoding="utf-8")
    say(f"wrote {path} and {figs}/paper-*.png")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
