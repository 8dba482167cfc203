"""navtool: plan and certify missions for robots whose motion is random.

The method is that of Shah, Tanner & Pahlajani, "Optimal navigation for vehicles with
stochastic dynamics": waypoints, one smooth domain per leg, and on each leg the
optimal feedback law u* = Σ Σᵀ Gᵀ ∇log g derived from the success function g.

The public API (:mod:`navtool.api`, docs/api.md)::

    import navtool
    mission = navtool.load_mission("missions/two_disks.toml")
    plan = navtool.plan(mission)
    cert = navtool.certify(plan, paths=4000, seed=1)
    navtool.export_firmware(plan, "firmware/")
"""

__version__ = "0.1.0"

from navtool.api import (  # noqa: E402 — the version first: the API's modules read it
    Certificate,
    Mission,
    Plan,
    certify,
    export_firmware,
    export_nav2,
    load_mission,
    plan,
)

__all__ = [
    "__version__",
    "Mission",
    "Plan",
    "Certificate",
    "load_mission",
    "plan",
    "certify",
    "export_firmware",
    "export_nav2",
]
