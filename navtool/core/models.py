"""Vehicle models: the SDE dq = b(q) dt + G(q) [u dt + Σ(q) dW] (paper eq. 1).

Every model exposes vectorised drift ``b``, input matrix ``G`` and diffusion ``Σ``
(arrays of states in, arrays out), the diffusion matrix A = G Σ Σᵀ Gᵀ, the optimal
law u* = Σ Σᵀ Gᵀ ∇log g (eq. 5) and the saturation of an input to the vehicle's bound.

Built in (docs/design.md §2):

* :class:`SingleIntegrator` in 1, 2 or 3 dimensions: b = 0, G = I, Σ = σ I.
* :class:`DubinsCar`, q = (x, y, θ): b = (v cos θ, v sin θ, 0), G = e_θ, Σ = σ
  (paper eq. 15; the OctoRoACH has v = 0.02 m/s, Σ = 0.25).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["SingleIntegrator", "DubinsCar", "VehicleModel", "car_kappa"]


@dataclass(frozen=True)
class SingleIntegrator:
    """Stochastic single integrator dq = u dt + σ dW in ``dim`` dimensions.

    Parameters
    ----------
    dim
        Spatial dimension: 1, 2 or 3.
    sigma
        Noise intensity σ > 0 (Σ = σ I).
    input_bound
        Bound on the Euclidean norm of the input, ``inf`` for unbounded.
    """

    dim: int
    sigma: float
    input_bound: float = float("inf")

    name = "single-integrator"

    def __post_init__(self) -> None:
        if self.dim not in (1, 2, 3):
            raise ValueError(f"dim must be 1, 2 or 3, got {self.dim}")
        if not self.sigma > 0:
            raise ValueError(f"sigma must be > 0, got {self.sigma}")
        if not self.input_bound > 0:
            raise ValueError(f"input_bound must be > 0, got {self.input_bound}")

    @property
    def state_dim(self) -> int:
        """Dimension n of the state."""
        return self.dim

    @property
    def input_dim(self) -> int:
        """Dimension m of the input."""
        return self.dim

    @property
    def spatial_dim(self) -> int:
        """Number of position coordinates (the first ones of the state)."""
        return self.dim

    def drift(self, q: np.ndarray) -> np.ndarray:
        """Drift b(q) = 0, shape ``(N, n)``."""
        return np.zeros_like(np.asarray(q, dtype=float))

    def input_matrix(self, q: np.ndarray) -> np.ndarray:
        """Input matrix G(q) = I, shape ``(N, n, m)``."""
        q = np.atleast_2d(q)
        return np.broadcast_to(np.eye(self.dim), (q.shape[0], self.dim, self.dim)).copy()

    def noise_covariance(self) -> np.ndarray:
        """Σ Σᵀ = σ² I, shape ``(m, m)``."""
        return self.sigma**2 * np.eye(self.dim)

    def optimal_input(self, grad_log_g: np.ndarray) -> np.ndarray:
        """Optimal law u* = Σ Σᵀ Gᵀ ∇log g = σ² ∇log g (eq. 5), shape ``(N, m)``."""
        return self.sigma**2 * np.asarray(grad_log_g, dtype=float)

    def saturate(self, u: np.ndarray) -> np.ndarray:
        """Project inputs onto the ball ‖u‖ ≤ ``input_bound`` (radially)."""
        u = np.asarray(u, dtype=float)
        if not np.isfinite(self.input_bound):
            return u.copy()
        norm = np.linalg.norm(u, axis=-1, keepdims=True)
        factor = np.minimum(1.0, self.input_bound / np.maximum(norm, 1e-300))
        return u * factor

    def running_cost(self, u: np.ndarray) -> np.ndarray:
        """L(u) = ½ uᵀ (Σ Σᵀ)⁻¹ u = ‖u‖² / (2σ²)."""
        u = np.asarray(u, dtype=float)
        return 0.5 * np.sum(u * u, axis=-1) / self.sigma**2


@dataclass(frozen=True)
class DubinsCar:
    """Stochastic Dubins car (paper eq. 15).

    dx = v cos θ dt, dy = v sin θ dt, dθ = ω dt + σ dW, with |ω| ≤ ``input_bound``.

    Parameters
    ----------
    speed
        Constant forward speed v > 0.
    sigma
        Heading noise intensity σ > 0 (the paper's Σ).
    input_bound
        Bound ω_max on the turn rate, ``inf`` for unbounded.
    """

    speed: float
    sigma: float
    input_bound: float = float("inf")

    name = "dubins"
    dim = 2

    def __post_init__(self) -> None:
        if not self.speed > 0:
            raise ValueError(f"speed must be > 0, got {self.speed}")
        if not self.sigma > 0:
            raise ValueError(f"sigma must be > 0, got {self.sigma}")
        if not self.input_bound > 0:
            raise ValueError(f"input_bound must be > 0, got {self.input_bound}")

    state_dim = 3
    input_dim = 1
    spatial_dim = 2

    def drift(self, q: np.ndarray) -> np.ndarray:
        """Drift b(q) = (v cos θ, v sin θ, 0), shape ``(N, 3)``."""
        q = np.atleast_2d(np.asarray(q, dtype=float))
        out = np.zeros_like(q)
        out[:, 0] = self.speed * np.cos(q[:, 2])
        out[:, 1] = self.speed * np.sin(q[:, 2])
        return out

    def input_matrix(self, q: np.ndarray) -> np.ndarray:
        """Input matrix G(q) = e_θ, shape ``(N, 3, 1)``."""
        q = np.atleast_2d(q)
        out = np.zeros((q.shape[0], 3, 1))
        out[:, 2, 0] = 1.0
        return out

    def noise_covariance(self) -> np.ndarray:
        """Σ Σᵀ = σ², shape ``(1, 1)``."""
        return np.array([[self.sigma**2]])

    def optimal_input(self, grad_log_g: np.ndarray) -> np.ndarray:
        """Optimal law ω* = σ² ∂_θ log g (eq. 5), shape ``(N, 1)``.

        ``grad_log_g`` holds (∂x, ∂y, ∂θ) of log g per state.
        """
        grad = np.atleast_2d(np.asarray(grad_log_g, dtype=float))
        return self.sigma**2 * grad[:, 2:3]

    def saturate(self, u: np.ndarray) -> np.ndarray:
        """Clip the turn rate to |ω| ≤ ``input_bound``."""
        u = np.asarray(u, dtype=float)
        return np.clip(u, -self.input_bound, self.input_bound)

    def running_cost(self, u: np.ndarray) -> np.ndarray:
        """L(u) = ω² / (2σ²)."""
        u = np.asarray(u, dtype=float)
        return 0.5 * np.sum(u * u, axis=-1) / self.sigma**2


VehicleModel = SingleIntegrator | DubinsCar


def car_kappa(speed: float, sigma: float, length_scale: float) -> float:
    r"""Dimensionless drift-to-diffusion ratio κ of the car on a leg.

    .. math:: \kappa = \frac{v}{\sigma^2 \ell}

    where ℓ is the world length of one canonical unit (the table's scale). Writing
    x = ℓ x̃ and t = t̃/σ² turns eq. (15) into dx̃ = κ cos θ dt̃, dθ = dW̃: the
    canonical success function depends on v, σ and ℓ through κ alone. (The tables
    issue writes this group as v·s/σ² with s the canonical-per-world scale 1/ℓ.)
    """
    return float(speed) / (float(sigma) ** 2 * float(length_scale))
