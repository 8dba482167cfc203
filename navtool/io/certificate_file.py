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


def read_certificate(path: str | Path) -> dict:
    """Read a certificate and check its format."""
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise FormatError("certificate not found", file=str(path)) from None
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise FormatError(f"not valid JSON ({exc})", file=str(path)) from None
    if not isinstance(data, dict) or data.get("format") != CERTIFICATE_FORMAT:
        raise FormatError(f"expected {CERTIFICATE_FORMAT!r}", file=str(path), field="format")
    return data
