"""navtool: plan and certify missions for robots whose motion is random.

The method is that of Shah, Tanner & Pahlajani, "Optimal navigation for vehicles with
stochastic dynamics": waypoints, one smooth domain per leg, and on each leg the
optimal feedback law u* = Σ Σᵀ Gᵀ ∇log g derived from the success function g.
"""

__all__ = ["__version__"]

__version__ = "0.1.0"
