"""certificate.json (format ``navtool.certificate/2``): what ``navtool certify`` found.

Written atomically; see docs/certificate-format.md. The file records the plan's sha256,
the seed and every setting the numbers depend on, the verdict and bounds, per-leg
detail, and the folded sampling ``state`` that ``navtool certify --resume`` continues.
An interrupted run writes the same document with ``"status": "interrupted"`` (a
checkpoint): its bounds are valid as they stand (confidence sequences hold at every
look), and resuming it gives the certificate of one uninterrupted run.

Nothing in the file depends on the machine, the worker count or the wall clock, so the
same plan, seed and options give the same bytes (``--timings`` adds a ``timings`` key
for those who want them).
"""

from __future__ import annotations

import json
import math
import platform
from pathlib import Path

from navtool import __version__
from navtool.errors import FormatError
from navtool.io.atomic import atomic_write_text

__all__ = [
    "CERTIFICATE_FORMAT", "certificate_json", "json_safe", "write_certificate",
    "read_certificate", "read_resume_state", "checkpoint_path",
]

CERTIFICATE_FORMAT = "navtool.certificate/2"


def _versions() -> dict:
    import numba
    import numpy
    import scipy

    return {"navtool": __version__, "python": platform.python_version(),
            "numpy": numpy.__version__, "scipy": scipy.__version__, "numba": numba.__version__}


def certificate_json(cert, *, plan_file: str | Path, plan_sha256: str, plan: dict,
                     status: str = "complete", output: str | Path | None = None,
                     timings: dict | None = None) -> dict:
    """The certificate document for a :class:`navtool.core.certification.Certificate`."""
    body = cert.to_json()
    for leg in body["legs"]:
        leg["index"] = int(leg["index"]) + 1  # legs are numbered 1 … N, as in the plan
    s = body["settings"]
    doc = {
        "format": CERTIFICATE_FORMAT,
        "status": status,
        "plan": {"file": str(plan_file), "sha256": plan_sha256,
                 "mission_sha256": plan["mission"]["sha256"], "legs": len(plan["legs"])},
        "start": list(map(float, plan["start"])),
        "seed": s["seed"],
        "paths": body["mission"]["paths"],
        "step": s["dt"],
        "control_rate": s["control_rate"],
        "confidence": s["confidence"],
        "versions": _versions(),
        "mission": body["mission"],
        "composable": body["composable"],
        "legs": body["legs"],
        "settings": s,
        "state": body["state"],
    }
    if output is not None:
        doc["output"] = str(output)
    if timings is not None:
        doc["timings"] = timings
    return json_safe(doc)


def json_safe(value):
    """Replace non-finite floats (e.g. the mean of no samples) by ``null``, recursively."""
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


def checkpoint_path(output: str | Path) -> Path:
    """Where an interrupted run keeps its state: ``X.json`` → ``X.checkpoint.json``."""
    out = Path(output)
    stem = out.name.removesuffix(".json")
    return out.with_name(stem + ".checkpoint.json")


def _proportion(data, fail, where: str) -> None:
    """``{estimate, lower, upper, successes, trials}``: 0 ≤ lower ≤ estimate ≤ upper ≤ 1."""
    if not isinstance(data, dict):
        raise fail(where, "expected an object")
    for key in ("successes", "trials"):
        v = data.get(key)
        if isinstance(v, bool) or not isinstance(v, int) or v < 0:
            raise fail(f"{where}.{key}", "expected an integer >= 0")
    if data["successes"] > data["trials"]:
        raise fail(f"{where}.successes", "expected at most the number of trials")
    for key in ("estimate", "lower", "upper"):
        v = data.get(key)
        if v is None and (key == "estimate" and data["trials"] == 0):
            continue
        if isinstance(v, bool) or not isinstance(v, int | float) or not 0.0 <= v <= 1.0:
            raise fail(f"{where}.{key}", "expected a probability from 0 to 1")
    if data.get("estimate") is not None and not \
            data["lower"] <= data["estimate"] <= data["upper"]:
        raise fail(where, "expected lower <= estimate <= upper")


def _probability(value) -> bool:
    return not isinstance(value, bool) and isinstance(value, int | float) \
        and 0.0 <= value <= 1.0


def read_certificate(path: str | Path) -> dict:
    """Read a certificate (or checkpoint) and validate what a reader relies on.

    Read with a size cap, strict JSON (no NaN, bounded integers and nesting); then the
    format and status; ``plan`` (file; sha256 and mission_sha256 as 64 lowercase hex
    digits; legs); ``start``; ``seed``, ``paths``, ``step``, ``control_rate``,
    ``confidence``; the mission's end-to-end proportion and bounds; one entry per leg,
    numbered 1 … N, with its ``success_from_arrivals`` proportion. The sampling
    ``state`` is checked by :func:`read_resume_state`. Every failure is one line
    naming the file and the field.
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
    if data.get("status") not in ("complete", "interrupted"):
        raise fail("status", "expected 'complete' or 'interrupted'")
    plan = data.get("plan")
    if not isinstance(plan, dict):
        raise fail("plan", "expected an object")
    if not isinstance(plan.get("file"), str) or len(plan["file"]) > 4096:
        raise fail("plan.file", "expected a path")
    for key in ("sha256", "mission_sha256"):
        if not isinstance(plan.get(key), str) or not re.fullmatch(r"[0-9a-f]{64}", plan[key]):
            raise fail(f"plan.{key}", "expected a sha256: 64 lowercase hex digits")
    start = data.get("start")
    if not isinstance(start, list) or not 1 <= len(start) <= 3 or not all(
            isinstance(v, int | float) and not isinstance(v, bool) for v in start):
        raise fail("start", "expected 1 to 3 numbers")
    for key, low in (("seed", 0), ("paths", 0)):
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
    _proportion(mission.get("success"), fail, "mission.success")
    for key in ("lower_bound", "upper_bound"):
        if not _probability(mission.get(key)):
            raise fail(f"mission.{key}", "expected a probability from 0 to 1")
    legs = data.get("legs")
    if not isinstance(legs, list) or not legs:
        raise fail("legs", "expected a list of at least one leg")
    if plan.get("legs") != len(legs):
        raise fail("plan.legs", f"expected {len(legs)} (the legs listed)")
    for i, leg in enumerate(legs):
        if not isinstance(leg, dict) or leg.get("index") != i + 1:
            raise fail(f"legs[{i}].index", f"expected {i + 1} (legs in order 1 … N)")
        _proportion(leg.get("success_from_arrivals"), fail,
                    f"legs[{i}].success_from_arrivals")
    return data


def read_resume_state(path: str | Path, n_legs: int, plan_sha256: str):
    """The :class:`~navtool.core.certification.SamplingState` of a certificate to resume.

    Checks that the certificate was made for the plan with ``plan_sha256`` and that its
    state is well formed; raises :class:`~navtool.errors.FormatError` naming the field.
    """
    from navtool.core.certification import SamplingState

    data = read_certificate(path)
    plan = data.get("plan")
    if not isinstance(plan, dict) or plan.get("sha256") != plan_sha256:
        raise FormatError("was made for another plan (its plan sha256 differs)",
                          file=str(path), field="plan.sha256")
    state = data.get("state")
    if not isinstance(state, dict):
        raise FormatError("missing: expected the sampling state", file=str(path),
                          field="state")
    try:
        return data, SamplingState.from_json(state, n_legs)
    except (KeyError, TypeError, ValueError, OverflowError) as exc:
        raise FormatError(f"malformed sampling state ({str(exc)[:80]})", file=str(path),
                          field="state") from None
