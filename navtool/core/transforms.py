"""Similarity maps that place a canonical leg in the world (docs/design.md §3).

world = offset + scale · R · canonical for positions; for the car the heading shifts by
the rotation angle, θ_world = θ_canonical + angle. Gradients transform covariantly:
∇_world = R ∇_canonical / scale for the spatial part, ∂θ unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Similarity", "rotation_2d", "rotation_aligning_x"]


def rotation_2d(angle: float) -> np.ndarray:
    """Rotation matrix R(α) = [[cos α, −sin α], [sin α, cos α]]."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s], [s, c]])


def rotation_aligning_x(direction: np.ndarray) -> np.ndarray:
    """A proper rotation R (3×3) with R e_x = direction/‖direction‖.

    The second column is chosen as horizontal as possible, so a leg's domain keeps its
    "width" axis in the x–y plane when it can.
    """
    d = np.asarray(direction, dtype=float)
    d = d / np.linalg.norm(d)
    up = np.array([0.0, 0.0, 1.0])
    e2 = np.cross(up, d)
    if np.linalg.norm(e2) < 1e-9:
        e2 = np.array([0.0, 1.0, 0.0])
    e2 /= np.linalg.norm(e2)
    e3 = np.cross(d, e2)
    return np.column_stack([d, e2, e3])


@dataclass(frozen=True)
class Similarity:
    """world = offset + scale · rotation · canonical.

    Parameters
    ----------
    offset
        World position of the canonical origin, shape ``(d,)``.
    scale
        Length of one canonical unit in world units (ℓ > 0).
    rotation
        Proper orthogonal matrix ``(d, d)``; in 1-D, ``[[1]]`` or ``[[-1]]`` (a flip).
    """

    offset: tuple[float, ...]
    scale: float
    rotation: tuple[tuple[float, ...], ...]

    @classmethod
    def from_angle(cls, offset, scale: float, angle: float) -> Similarity:
        """Build a 2-D similarity (or 1-D: angle 0 or π)."""
        offset = tuple(float(v) for v in np.ravel(offset))
        if len(offset) == 1:
            sign = 1.0 if np.cos(angle) >= 0 else -1.0
            return cls(offset, float(scale), ((sign,),))
        rot = rotation_2d(angle)
        return cls(offset, float(scale), tuple(tuple(float(v) for v in row) for row in rot))

    @classmethod
    def from_matrix(cls, offset, scale: float, rotation: np.ndarray) -> Similarity:
        """Build from an explicit rotation matrix."""
        return cls(
            tuple(float(v) for v in np.ravel(offset)),
            float(scale),
            tuple(tuple(float(v) for v in row) for row in np.asarray(rotation, dtype=float)),
        )

    @property
    def dim(self) -> int:
        """Spatial dimension."""
        return len(self.offset)

    @property
    def matrix(self) -> np.ndarray:
        """The rotation as an array."""
        return np.asarray(self.rotation, dtype=float)

    @property
    def angle(self) -> float:
        """Rotation angle from the x-axis (1-D: 0 or π; 2-D: atan2; 3-D: of R e_x in x–y)."""
        r = self.matrix
        return float(np.arctan2(r[1, 0], r[0, 0])) if self.dim > 1 else (
            0.0 if r[0, 0] > 0 else float(np.pi)
        )

    def to_world(self, canonical: np.ndarray) -> np.ndarray:
        """Map canonical positions ``(N, d)`` to the world."""
        p = np.atleast_2d(np.asarray(canonical, dtype=float))
        return np.asarray(self.offset) + self.scale * p @ self.matrix.T

    def to_canonical(self, world: np.ndarray) -> np.ndarray:
        """Map world positions ``(N, d)`` to canonical ones."""
        p = np.atleast_2d(np.asarray(world, dtype=float))
        return (p - np.asarray(self.offset)) @ self.matrix / self.scale

    def gradient_to_world(self, grad_canonical: np.ndarray) -> np.ndarray:
        """Map spatial gradients: ∇_world f = R ∇_canonical f / scale."""
        g = np.atleast_2d(np.asarray(grad_canonical, dtype=float))
        return g @ self.matrix.T / self.scale

    def to_json(self) -> dict:
        """JSON form: offset, scale, angle (1-D/2-D) or rotation (3-D)."""
        out: dict = {"offset": list(self.offset), "scale": self.scale}
        if self.dim <= 2:
            out["angle"] = self.angle
        else:
            out["rotation"] = [list(row) for row in self.rotation]
        return out
