"""The time-aware law end to end: the mission keys, plan files, and two_disks_fast.

two_disks_fast is missions/two_disks.toml with ``[law] nominal_speed = 0.2``. Its checks:
``navtool plan --require 0.99`` certifies it (PASS from the anytime-valid end-to-end
stream), and its median mission time is at most a tenth of the q = 0 law's, shown with
distribution-free bounds on both medians (order statistics of the per-path mission
times; binomial, 99.9 % each) from the same seed.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from click.testing import CliRunner
from conftest import REPO
from scipy import stats as st

from navtool.cli.main import cli
from navtool.errors import InputError
from navtool.io.mission import load_mission

TWO_DISKS = (REPO / "missions" / "two_disks.toml").read_text()
FAST = REPO / "missions" / "two_disks_fast.toml"


def run(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


def with_law(folder, law: str, text: str = TWO_DISKS, name: str = "m.toml"):
    path = folder / name
    path.write_text(text + "\n[law]\n" + law + "\n")
    return path


# ------------------------------------------------------------------ mission keys
def test_law_time_cost_and_nominal_speed_keys(tmp_path):
    m = load_mission(with_law(tmp_path, "nominal_speed = 0.2"))
    assert m.law.time_cost == pytest.approx(8.0)  # v²/(2σ²), σ = 0.05
    assert m.law.nominal_speed == 0.2
    m = load_mission(with_law(tmp_path, "time_cost = 2.5"))
    assert m.law.time_cost == 2.5 and m.law.nominal_speed is None
    assert load_mission(REPO / "missions" / "two_disks.toml").law.time_cost == 0.0
    assert load_mission(FAST).law.nominal_speed == 0.2


@pytest.mark.parametrize("law,field,words", [
    ("time_cost = 1.0\nnominal_speed = 0.1", "law.nominal_speed", "not both"),
    ("time_cost = -1.0", "law.time_cost", ">= 0"),
    ("nominal_speed = 'fast'", "law.nominal_speed", "number"),
    ("nominal_speed = 1.5", "law.nominal_speed", "input bound"),
    ("time_cost = 1000.0", "law.time_cost", "input bound"),  # σ√(2q) = 2.2 m/s > 1
])
def test_bad_time_cost_is_one_line_naming_the_field(tmp_path, law, field, words):
    path = with_law(tmp_path, law)
    with pytest.raises(InputError) as exc:
        load_mission(path)
    assert exc.value.field == field and words in str(exc.value)
    r = run("plan", path, "-o", tmp_path / "p.json")
    assert r.exit_code == 1 and len(r.output.strip().splitlines()) == 1, r.output
    assert field in r.output and str(path) in r.output
    assert not (tmp_path / "p.json").exists()


def test_car_takes_time_cost_and_refuses_nominal_speed(tmp_path):
    car = (REPO / "missions" / "car_corridor.toml").read_text()
    m = load_mission(with_law(tmp_path, "time_cost = 0.5", car, "car.toml"))
    assert m.law.time_cost == 0.5 and m.law.nominal_speed is None
    path = with_law(tmp_path, "nominal_speed = 0.02", car, "car2.toml")
    with pytest.raises(InputError) as exc:
        load_mission(path)
    assert exc.value.field == "law.nominal_speed" and "time_cost" in str(exc.value)
    r = run("plan", path, "-o", tmp_path / "p.json")
    assert r.exit_code == 1 and len(r.output.strip().splitlines()) == 1, r.output
    assert "law.nominal_speed" in r.output and not (tmp_path / "p.json").exists()


def test_car_margin_leg_carries_mu_and_its_own_kappa():
    from navtool.core.control import margin_leg, time_cost_resolution
    from navtool.core.models import DubinsCar, car_kappa
    from navtool.core.tables import CanonicalLeg

    model = DubinsCar(speed=0.02, sigma=0.25, input_bound=0.5)
    leg = CanonicalLeg("dubins", 2, (1.0, 0.3), 4.0, (0.55, 0.0), 0.05, 1.5)
    for margin in (0.0, 0.02):
        law, lam = margin_leg(leg, 0.4, margin, model, time_cost=0.1)
        assert law.mu == pytest.approx(0.1 / 0.25**2)  # μ = q/σ², scale-free
        assert law.kappa == pytest.approx(car_kappa(0.02, 0.25, 0.4 / lam))
        # decay of log ψ per cell along a straight run: (μ/κ)h = q·h_world/v
        assert time_cost_resolution(law, 128) == pytest.approx(
            0.1 * (2 * 0.4 / lam / 128) / 0.02)


def test_plan_file_time_cost_is_validated(tmp_path):
    from navtool.errors import FormatError
    from navtool.io.plan_file import read_plan

    mission = with_law(tmp_path, "time_cost = 2.0",
                       (REPO / "missions" / "particle_1d.toml").read_text())
    out = tmp_path / "p.plan.json"
    r = run("plan", mission, "-o", out)
    assert r.exit_code == 0, r.output
    plan = json.loads(out.read_text())
    assert plan["law"]["time_cost"] == 2.0
    mu = plan["legs"][0]["law"]["table"]["leg"]["mu"]
    scale = plan["legs"][0]["table"]["transform"]["scale"]
    lam = plan["legs"][0]["law"]["scale"]
    sigma = plan["vehicle"]["sigma"]
    assert mu == pytest.approx(2 * 2.0 * (scale / lam) ** 2 / sigma**2)
    read_plan(out)
    plan["law"]["time_cost"] = -1.0
    out.write_text(json.dumps(plan))
    with pytest.raises(FormatError) as exc:
        read_plan(out)
    assert exc.value.field == "law.time_cost"
    # a q = 0 plan carries no time_cost key (plans of the paper's law keep their bytes)
    r = run("plan", REPO / "missions" / "particle_1d.toml", "-o", tmp_path / "q0.json")
    assert r.exit_code == 0 and "time_cost" not in json.loads(
        (tmp_path / "q0.json").read_text())["law"]


# ------------------------------------------------------------------ two_disks_fast
def _mission_times(plan, n: int, seed: int) -> np.ndarray:
    """Per-path mission times of the successful paths of ``n`` runs from the start."""
    from navtool.core.simulate import simulate

    _model, rate, legs = plan.placed_legs()
    start = np.asarray(plan.data["start"], dtype=float)
    res = simulate(legs, np.repeat(start[None], n, axis=0), control_rate=rate, seed=seed,
                   workers=2)
    ok = res.success()
    return np.sort(res.time[ok].sum(axis=1)), int(np.count_nonzero(ok))


def _median_bounds(sorted_times: np.ndarray, conf: float) -> tuple[float, float]:
    """Distribution-free (lower, upper) bounds of the median, each at ``conf``.

    P(x_(k) ≤ median) = P(Bin(n, ½) ≥ k): the lower bound is x_(l) with l the largest k
    such that P(Bin ≥ k) ≥ conf, the upper x_(u) with P(Bin ≤ u − 1) ≥ conf.
    """
    n = sorted_times.size
    lo = int(st.binom.ppf(1.0 - conf, n, 0.5))  # P(Bin ≤ lo) ≥ 1 − conf
    up = int(st.binom.ppf(conf, n, 0.5)) + 1
    lo = max(lo, 1)
    return float(sorted_times[lo - 1]), float(sorted_times[min(up, n) - 1])


@pytest.mark.slow
def test_two_disks_fast_certifies_and_is_ten_times_faster(tmp_path):
    import navtool

    plan_path = tmp_path / "fast.plan.json"
    r = run("plan", FAST, "--require", 0.99, "--paths", 1024, "-o", plan_path)
    assert r.exit_code == 0, r.output
    assert "PASS" in r.output
    cert = json.loads((tmp_path / "fast.certificate.json").read_text())
    assert cert["mission"]["decision"] == "PASS"
    assert cert["mission"]["lower_bound"] >= 0.99
    fast = navtool.Plan.from_file(plan_path)
    plan = json.loads(plan_path.read_text())
    assert plan["law"]["time_cost"] == pytest.approx(8.0)
    for rep in cert["legs"]:
        # the certificate reports the input effort and the saturated share of every leg
        energy = rep["control_cost"]["mean"]
        assert math.isfinite(energy) and energy > 0
        assert 0.0 <= rep["saturated_share"] <= 0.01
    # leg 1 starts at the start waypoint (later legs at arrivals on the previous goal
    # sphere, 80 cost units per metre away from it): energy + q·E[τ] matches the law
    # table's −log ψ there within 6 % (measured +3 %: the table's scheme decays at
    # ρ ≈ 0.97 √μ and the law it drives is slightly slower than the exact optimum)
    first = cert["legs"][0]
    total = first["control_cost"]["mean"] + 8.0 * first["time_to_goal"]["mean"]
    assert abs(total / plan["legs"][0]["expected_cost"] - 1.0) <= 0.06, total
    slow = navtool.plan(REPO / "missions" / "two_disks.toml")
    n, conf = 256, 0.999
    t_fast, k_fast = _mission_times(fast, n, seed=3)
    t_slow, k_slow = _mission_times(slow, n, seed=3)
    assert k_fast >= 250 and k_slow >= 200
    _, fast_up = _median_bounds(t_fast, conf)
    slow_lo, _ = _median_bounds(t_slow, conf)
    # measured medians 64 s against 1550–2430 s
    assert fast_up <= slow_lo / 10.0, (fast_up, slow_lo)


def test_a_time_cost_the_tables_cannot_resolve_is_refused(tmp_path):
    # v = 0.9 m/s: ψ's decay length σ²/v = 2.8 mm against 10.5 mm cells of leg 1's
    # finest (512-cell) law table, e^-3.8 per cell: refused with one line
    path = with_law(tmp_path, "nominal_speed = 0.9")
    out = tmp_path / "p.json"
    r = run("plan", path, "-o", out)
    assert r.exit_code == 1, r.output
    line = [ln for ln in r.output.splitlines() if ln.startswith("Error")]
    assert len(line) == 1 and "leg 1" in line[0] and "nominal_speed" in line[0], r.output
    assert not out.exists()


@pytest.mark.slow
def test_noisy_two_disks_reaches_0p99_only_with_the_time_cost(tmp_path):
    """two_disks_noisy (σ = 0.5, |u| ≤ 2, 50 Hz): the paper's cost stops short of 0.99
    (its margins cannot grow on the limiting leg: UNDECIDED, exit 4, with the line);
    paying for time (two_disks_noisy_fast, v = 1 m/s) it PASSes (make bench:
    plan_require). Fixed seeds: the verdicts are deterministic."""
    noisy = REPO / "missions" / "two_disks_noisy.toml"
    fast = REPO / "missions" / "two_disks_noisy_fast.toml"
    r = run("-q", "plan", fast, "--require", 0.99, "--engine", "threads",
            "-o", tmp_path / "fast.plan.json")
    assert r.exit_code == 0, r.output
    cert = json.loads((tmp_path / "fast.certificate.json").read_text())
    assert cert["mission"]["decision"] == "PASS" and cert["mission"]["lower_bound"] >= 0.99
    r = run("-q", "plan", noisy, "--require", 0.99, "--engine", "threads",
            "-o", tmp_path / "slow.plan.json")
    assert r.exit_code in (3, 4), r.output
    line = r.stderr.strip().splitlines()[-1]
    assert line.startswith("navtool: requirement 0.99 not reached") and "limiting leg" in line
