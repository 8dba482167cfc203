"""Superellipse and superellipsoid domains (docs/design.md §3).

D = { x : F(x) < 1 },  F(x) = Σ_k |y_k / a_k|^p,  y = Rᵀ (x − c) / 1,

with semi-axes a_k > 0 and exponent p ≥ 2. For p ≥ 2 the function |t|^p is C², so ∂D
is a C² curve (surface): p = 2 is the ellipse, p = 4 a rounded rectangle like the
paper's corridor domains, large p approaches a box. In 1-D the domain is the interval
(c − a, c + a).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from navtool.core.transforms import rotation_2d

__all__ = ["Superellipse"]


@dataclass(frozen=True)
class Superellipse:
    """A superellipse (2-D), superellipsoid (3-D) or interval (1-D).

    Parameters
    ----------
    center
        Centre c, shape ``(d,)``.
    semi_axes
        Semi-axes a_k > 0 along the body axes.
    exponent
        p ≥ 2 (ignored in 1-D).
    rotation
        Body-to-world rotation R, ``(d, d)``; the first body axis is the leg's axis.
    """

    center: tuple[float, ...]
    semi_axes: tuple[float, ...]
    exponent: float
    rotation: tuple[tuple[float, ...], ...]

    def __post_init__(self) -> None:
        d = len(self.center)
        if len(self.semi_axes) != d or len(self.rotation) != d:
            raise ValueError("center, semi_axes and rotation must have the same dimension")
        if any(a <= 0 for a in self.semi_axes):
            raise ValueError("semi-axes must be > 0")
        if d > 1 and self.exponent < 2:
            raise ValueError("exponent must be >= 2 for a C² boundary")

    @classmethod
    def make(cls, center, semi_axes, exponent: float = 2.0, angle: float = 0.0,
             rotation=None) -> Superellipse:
        """Build from a centre, semi-axes and an angle (2-D) or a rotation matrix."""
        center = tuple(float(v) for v in np.ravel(center))
        d = len(center)
        if rotation is None:
            if d == 1:
                rotation = np.array([[1.0]])
            elif d == 2:
                rotation = rotation_2d(angle)
            else:
                rotation = np.eye(3)
        rot = tuple(tuple(float(v) for v in row) for row in np.asarray(rotation, dtype=float))
        return cls(center, tuple(float(a) for a in semi_axes), float(exponent), rot)

    @property
    def dim(self) -> int:
        """Spatial dimension."""
        return len(self.center)

    @property
    def angle(self) -> float:
        """Angle of the first body axis from the world x-axis (radians)."""
        r = np.asarray(self.rotation)
        if self.dim == 1:
            return 0.0 if r[0, 0] > 0 else float(np.pi)
        return float(np.arctan2(r[1, 0], r[0, 0]))

    def to_body(self, points: np.ndarray) -> np.ndarray:
        """Body coordinates y = Rᵀ (x − c) of world points ``(N, d)``."""
        p = np.atleast_2d(np.asarray(points, dtype=float))
        return (p - np.asarray(self.center)) @ np.asarray(self.rotation)

    def level(self, points: np.ndarray) -> np.ndarray:
        """F(x) = Σ |y_k/a_k|^p: < 1 inside, = 1 on ∂D, > 1 outside."""
        y = self.to_body(points) / np.asarray(self.semi_axes)
        p = 2.0 if self.dim == 1 else self.exponent
        return np.sum(np.abs(y) ** p, axis=1)

    def contains(self, points: np.ndarray) -> np.ndarray:
        """Whether each point lies in the open domain."""
        return self.level(points) < 1.0

    def boundary(self, n: int = 256) -> np.ndarray:
        """Points on ∂D (2-D: ``n`` points by the superellipse parametrisation).

        y₁ = a sgn(cos t)|cos t|^{2/p}, y₂ = b sgn(sin t)|sin t|^{2/p}.
        """
        if self.dim == 1:
            a = self.semi_axes[0]
            return np.array([[self.center[0] - a], [self.center[0] + a]])
        if self.dim != 2:
            raise ValueError("boundary() draws 1-D and 2-D domains")
        t = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
        e = 2.0 / self.exponent
        c, s = np.cos(t), np.sin(t)
        y = np.column_stack([
            self.semi_axes[0] * np.sign(c) * np.abs(c) ** e,
            self.semi_axes[1] * np.sign(s) * np.abs(s) ** e,
        ])
        return np.asarray(self.center) + y @ np.asarray(self.rotation).T

    def area(self) -> float:
        """Area (2-D), volume (3-D) or length (1-D).

        2-D: 4ab Γ(1+1/p)² / Γ(1+2/p); 3-D: 8abc Γ(1+1/p)³ / Γ(1+3/p).
        """
        from math import gamma

        a = self.semi_axes
        p = self.exponent
        if self.dim == 1:
            return 2.0 * a[0]
        if self.dim == 2:
            return 4 * a[0] * a[1] * gamma(1 + 1 / p) ** 2 / gamma(1 + 2 / p)
        return 8 * a[0] * a[1] * a[2] * gamma(1 + 1 / p) ** 3 / gamma(1 + 3 / p)

    def to_json(self) -> dict:
        """The plan file's form: shape, center, semi_axes, angle (or rotation), exponent."""
        out: dict = {
            "shape": "superellipse" if self.dim == 2 else (
                "interval" if self.dim == 1 else "superellipsoid"),
            "center": list(self.center),
            "semi_axes": list(self.semi_axes),
            "exponent": self.exponent,
        }
        if self.dim <= 2:
            out["angle"] = self.angle
        else:
            out["rotation"] = [list(r) for r in self.rotation]
        return out
