"""certificate.json (format ``navtool.certificate/1``): what ``navtool certify`` found.

Written atomically; see docs/certificate-format.md. The file records the plan's sha256,
the seed, path counts, step, control rate and package versions, so the numbers can be
reproduced, and every figure: per leg ``success`` (from the previous leg's arrival
states), ``success_worst_start`` with its one-sided bounds, cost, time, inputs and the
grid's closed-loop number; for the mission the end-to-end success and ``lower_bound``.
"""

from __future__ import annotations

import json
import platform
from pathlib import Path

from navtool import __version__
from navtool.errors import FormatError
from navtool.io.atomic import atomic_write_text

__all__ = [
    "CERTIFICATE_FORMAT", "certificate_json", "json_safe", "write_certificate",
    "read_certificate",
]

CERTIFICATE_FORMAT = "navtool.certificate/1"


def _versions() -> dict:
    import numba
    import numpy
    import scipy

    return {"navtool": __version__, "python": platform.python_version(),
            "numpy": numpy.__version__, "scipy": scipy.__version__, "numba": numba.__version__}


def certificate_json(cert, *, plan_file: str | Path, plan_sha256: str, plan: dict) -> dict:
    """The certificate document for a :class:`navtool.core.certification.Certificate`."""
    body = cert.to_json()
    for leg in body["legs"]:
        leg["index"] = int(leg["index"]) + 1  # legs are numbered 1 … N, as in the plan
        leg["success"] = leg["success_from_arrivals"]
    s = body["settings"]
    return json_safe({
        "format": CERTIFICATE_FORMAT,
        "plan": {"file": str(plan_file), "sha256": plan_sha256,
                 "mission_sha256": plan["mission"]["sha256"], "legs": len(plan["legs"])},
        "seed": s["seed"],
        "paths": s["paths"],
        "step": s["dt"],
        "control_rate": s["control_rate"],
        "confidence": s["confidence"],
        "versions": _versions(),
        "mission": body["mission"],
        "legs": body["legs"],
        "settings": s,
    })


def json_safe(value):
    """Replace non-finite floats (e.g. the mean of no samples) by ``null``, recursively."""
    import math

    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_safe(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if hasattr(value, "item") and not isinstance(value, str):
        return json_safe(value.item())
    return value


def write_certificate(doc: dict, path: str | Path) -> None:
    """Write a certificate document atomically."""
    atomic_write_text(path, json.dumps(json_safe(doc), indent=1, allow_nan=False) + "\n")


def _proportion(data, fail, where: str) -> None:
    """``{estimate, lower, upper, successes, trials}``: 0 ≤ lower ≤ estimate ≤ upper ≤ 1."""
    if not isinstance(data, dict):
        raise fail(where, "expected an object")
    for key in ("estimate", "lower", "upper"):
        v = data.get(key)
        if v is None and key == "estimate" and data.get("trials") == 0:
            continue
        if isinstance(v, bool) or not isinstance(v, int | float) or not 0.0 <= v <= 1.0:
            raise fail(f"{where}.{key}", "expected a probability from 0 to 1")
    for key in ("successes", "trials"):
        v = data.get(key)
        if isinstance(v, bool) or not isinstance(v, int) or v < 0:
            raise fail(f"{where}.{key}", "expected an integer >= 0")
    if data["successes"] > data["trials"]:
        raise fail(f"{where}.successes", "expected at most the number of trials")
    if data.get("estimate") is not None and not \
            data["lower"] <= data["estimate"] <= data["upper"]:
        raise fail(where, "expected lower <= estimate <= upper")


def read_certificate(path: str | Path) -> dict:
    """Read a certificate and validate what a reader relies on.

    The format string; ``plan`` (file, sha256 and mission_sha256 as 64 lowercase hex
    digits, legs); ``seed``, ``paths``, ``step``, ``control_rate``, ``confidence``; the
    mission's end-to-end proportion and lower bound; one entry per leg, numbered 1 … N,
    with its ``success`` proportion. Every failure is one line naming file and field.
    """
    import re

    from navtool.io.reading import parse_json, quoted, read_capped

    path = Path(path)
    data = parse_json(read_capped(path, "certificate"), path, "certificate")

    def fail(field: str, message: str) -> FormatError:
        return FormatError(message, file=str(path), field=field)

    if not isinstance(data, dict) or data.get("format") != CERTIFICATE_FORMAT:
        got = data.get("format") if isinstance(data, dict) else None
        raise fail("format", f"expected {CERTIFICATE_FORMAT!r}, got {quoted(got, 40)}")
    plan = data.get("plan")
    if not isinstance(plan, dict):
        raise fail("plan", "expected an object")
    if not isinstance(plan.get("file"), str) or len(plan["file"]) > 4096:
        raise fail("plan.file", "expected a path")
    for key in ("sha256", "mission_sha256"):
        if not isinstance(plan.get(key), str) or not re.fullmatch(r"[0-9a-f]{64}", plan[key]):
            raise fail(f"plan.{key}", "expected a sha256: 64 lowercase hex digits")
    for key, low in (("seed", 0), ("paths", 1)):
        v = data.get(key)
        if isinstance(v, bool) or not isinstance(v, int) or v < low:
            raise fail(key, f"expected an integer >= {low}")
    for key in ("step", "control_rate"):
        v = data.get(key)
        if isinstance(v, bool) or not isinstance(v, int | float) or not v > 0:
            raise fail(key, "expected a number > 0")
    conf = data.get("confidence")
    if isinstance(conf, bool) or not isinstance(conf, int | float) or not 0 < conf < 1:
        raise fail("confidence", "expected a probability strictly between 0 and 1")
    mission = data.get("mission")
    if not isinstance(mission, dict):
        raise fail("mission", "expected an object")
    _proportion(mission.get("success_end_to_end"), fail, "mission.success_end_to_end")
    lb = mission.get("lower_bound")
    if isinstance(lb, bool) or not isinstance(lb, int | float) or not 0 <= lb <= 1:
        raise fail("mission.lower_bound", "expected a probability from 0 to 1")
    legs = data.get("legs")
    if not isinstance(legs, list) or not legs:
        raise fail("legs", "expected a list of at least one leg")
    if plan.get("legs") != len(legs):
        raise fail("plan.legs", f"expected {len(legs)} (the legs listed)")
    for i, leg in enumerate(legs):
        if not isinstance(leg, dict) or leg.get("index") != i + 1:
            raise fail(f"legs[{i}].index", f"expected {i + 1} (legs in order 1 … N)")
        _proportion(leg.get("success"), fail, f"legs[{i}].success")
    return data
