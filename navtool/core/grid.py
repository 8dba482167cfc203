"""Uniform node grids over canonical domains and multilinear interpolation on them.

A table stores fields on the nodes of a uniform grid. Axis k has ``count[k]`` nodes at
``lower[k] + j * spacing[k]``; a periodic axis (the car's heading) wraps, node
``count[k]`` being node 0 again. Interpolation is multilinear (bilinear in 2-D,
trilinear in 3-D), with points clamped into the box on non-periodic axes. The same
rule is used by Python, by the compiled simulation kernel and by the generated C
firmware, so all three compute the same control from the same table.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

__all__ = ["UniformGrid", "interpolate", "interpolate_kernel"]


@dataclass(frozen=True)
class UniformGrid:
    """A uniform node grid.

    Parameters
    ----------
    lower
        Coordinate of node 0 on each axis.
    spacing
        Node spacing on each axis (> 0).
    count
        Number of nodes on each axis.
    periodic
        Whether each axis wraps around (period ``count * spacing``).
    """

    lower: tuple[float, ...]
    spacing: tuple[float, ...]
    count: tuple[int, ...]
    periodic: tuple[bool, ...]

    def __post_init__(self) -> None:
        n = len(self.lower)
        if not (len(self.spacing) == len(self.count) == len(self.periodic) == n):
            raise ValueError("lower, spacing, count and periodic must have one entry per axis")
        if any(h <= 0 for h in self.spacing) or any(c < 2 for c in self.count):
            raise ValueError("spacing must be > 0 and count >= 2 on every axis")

    @property
    def ndim(self) -> int:
        """Number of axes."""
        return len(self.lower)

    @property
    def shape(self) -> tuple[int, ...]:
        """Array shape of a field on this grid."""
        return tuple(int(c) for c in self.count)

    def axis(self, k: int) -> np.ndarray:
        """Node coordinates on axis ``k``."""
        return self.lower[k] + self.spacing[k] * np.arange(self.count[k])

    def axes(self) -> tuple[np.ndarray, ...]:
        """Node coordinates on every axis."""
        return tuple(self.axis(k) for k in range(self.ndim))

    def nodes(self) -> np.ndarray:
        """All node coordinates, shape ``(*shape, ndim)`` (``indexing='ij'``)."""
        return np.stack(np.meshgrid(*self.axes(), indexing="ij"), axis=-1)

    def as_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(lower, spacing, count, periodic) as arrays, for the compiled kernel."""
        return (
            np.asarray(self.lower, dtype=np.float64),
            np.asarray(self.spacing, dtype=np.float64),
            np.asarray(self.count, dtype=np.int64),
            np.asarray(self.periodic, dtype=np.bool_),
        )


@numba.njit(cache=True)
def interpolate_kernel(fields, lower, spacing, count, periodic, point, out):
    """Multilinear interpolation of several fields at one point (compiled).

    Parameters
    ----------
    fields
        Array of shape ``(nfields, prod(count))``: each field flattened in C order.
    lower, spacing, count, periodic
        The grid, as from :meth:`UniformGrid.as_arrays`.
    point
        Coordinates, shape ``(ndim,)``.
    out
        Output, shape ``(nfields,)``.

    Notes
    -----
    On each axis the cell index is i = ⌊(x − lower)/h⌋ and the weight
    t = (x − lower)/h − i; a non-periodic axis clamps x into [lower, lower + (count−1)h]
    (and i into [0, count − 2]); a periodic axis wraps i modulo count.
    The value is Σ over the 2^ndim corners of Π_k (t_k or 1 − t_k) · f(corner).
    """
    ndim = lower.shape[0]
    nf = fields.shape[0]
    idx = np.empty(ndim, dtype=np.int64)
    idx1 = np.empty(ndim, dtype=np.int64)
    wts = np.empty(ndim)
    strides = np.empty(ndim, dtype=np.int64)
    s = 1
    for k in range(ndim - 1, -1, -1):
        strides[k] = s
        s *= count[k]
    for k in range(ndim):
        u = (point[k] - lower[k]) / spacing[k]
        if periodic[k]:
            i = int(np.floor(u))
            t = u - i
            i = i % count[k]
            idx[k] = i
            idx1[k] = (i + 1) % count[k]
        else:
            if not (u > 0.0):  # also catches NaN
                u = 0.0
            top = count[k] - 1.0
            if u > top:
                u = top
            i = int(np.floor(u))
            if i > count[k] - 2:
                i = count[k] - 2
            t = u - i
            idx[k] = i
            idx1[k] = i + 1
        wts[k] = t
    for f in range(nf):
        out[f] = 0.0
    for corner in range(1 << ndim):
        w = 1.0
        flat = 0
        for k in range(ndim):
            if (corner >> k) & 1:
                w *= wts[k]
                flat += idx1[k] * strides[k]
            else:
                w *= 1.0 - wts[k]
                flat += idx[k] * strides[k]
        if w != 0.0:
            for f in range(nf):
                out[f] += w * fields[f, flat]


@numba.njit(cache=True)
def _interpolate_many(fields, lower, spacing, count, periodic, points, out):
    for j in range(points.shape[0]):
        interpolate_kernel(fields, lower, spacing, count, periodic, points[j], out[j])


def interpolate(grid: UniformGrid, fields: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Multilinear interpolation of fields on ``grid`` at many points.

    Parameters
    ----------
    grid
        The node grid.
    fields
        Shape ``(nfields, *grid.shape)`` or ``grid.shape`` for one field.
    points
        Shape ``(N, grid.ndim)``.

    Returns
    -------
    numpy.ndarray
        Shape ``(N, nfields)``, or ``(N,)`` for one field.
    """
    fields = np.asarray(fields, dtype=np.float64)
    single = fields.shape == grid.shape
    flat = fields.reshape(1 if single else fields.shape[0], -1)
    flat = np.ascontiguousarray(flat)
    pts = np.ascontiguousarray(np.atleast_2d(np.asarray(points, dtype=np.float64)))
    if pts.shape[1] != grid.ndim:
        raise ValueError(f"points must have {grid.ndim} columns, got {pts.shape[1]}")
    out = np.empty((pts.shape[0], flat.shape[0]))
    _interpolate_many(flat, *grid.as_arrays(), pts, out)
    return out[:, 0] if single else out
