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
_MAX_BYTES = 64 * 1024 * 1024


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


def read_certificate(path: str | Path) -> dict:
    """Read a certificate (or checkpoint) and check its format."""
    path = Path(path)
    if not path.exists():
        raise FormatError("certificate not found", file=str(path))
    if not path.is_file():
        raise FormatError("not a regular file", file=str(path))
    if path.stat().st_size > _MAX_BYTES:
        raise FormatError(f"larger than {_MAX_BYTES >> 20} MiB: not a certificate",
                          file=str(path))
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError, RecursionError, ValueError) as exc:
        raise FormatError(f"not valid JSON ({str(exc)[:80]})", file=str(path)) from None
    if not isinstance(data, dict) or data.get("format") != CERTIFICATE_FORMAT:
        got = data.get("format") if isinstance(data, dict) else None
        raise FormatError(f"expected {CERTIFICATE_FORMAT!r}, got {str(got)[:40]!r}",
                          file=str(path), field="format")
    if data.get("status") not in ("complete", "interrupted"):
        raise FormatError("expected 'complete' or 'interrupted'", file=str(path),
                          field="status")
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
