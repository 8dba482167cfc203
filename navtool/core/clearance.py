r"""A certified clearance raster of a planar free space: fast, rigorous bounds.

Domain fitting and routing ask the free space the same questions thousands of times
(is this point free, is this segment free, how far can this domain grow). This raster
answers them in a few array operations, rigorously on the safe side, and leaves the
exact pieces (:mod:`navtool.core.free_space`) only the rare undecided cases.

Construction (cells of side h over the bounding box, with a frame of one cell):

1. *Occupied* cells: every cell that may meet an obstacle or the outside of the bounds —
   cells whose centre lies within h/√2 of an obstacle or bounds edge, or within r + h/√2
   of a disk's centre (a compiled loop over each piece's window of cells), and every
   cell not 4-connected to the start through unoccupied cells (obstacle interiors,
   the outside, other free components: a 4-connected step between cell centres h apart
   crosses an edge within h/2 of one of the two centres, so the edge bands are
   watertight).
2. D(x) = distance from the centre x of an unoccupied cell to the nearest occupied
   centre (the exact Euclidean distance transform, ``scipy.ndimage``).
3. Every obstacle point o lies in an occupied cell, so for every point y of the cell of
   x, |y − o| ≥ D(x) − h/√2 − h/√2:

   .. math:: \operatorname{dist}(y, O) \ge D(x) - \sqrt{2}\,h,

   and the cell is *certified* at clearance c when D(x) − √2 h ≥ c: all of it is free.

Uses: a point in a certified cell is free, a segment whose cells are all certified is
free; and the scale bound of a placed domain D(ℓ) = z + ℓS (S convex, 0 inside,
inradius r_in about 0): if a non-certified cell meets D(ℓ), the segment from z into it
inside D(ℓ) first enters a non-certified cell 8-adjacent to a certified one (a *rim*
cell) that meets D(ℓ), whose centre lies in D(ℓ) ⊕ B(h/√2) ⊂ D(ℓ + h/(√2 r_in)). So

.. math:: \ell \le \min_{x \in \text{rim}} \gamma_S(x - z) - \frac{h}{\sqrt 2\, r_{in}}

(γ_S the gauge, bounded from below on the safe side) proves D(ℓ) ⊂ free with no further
check. The cost is conservatism of about 2√2 h at the wall, which the exact pieces
recover for the placements finally chosen (:mod:`navtool.core.domains`).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from navtool.core.convex import ConvexBody, gauge_lower_bound

__all__ = ["ClearanceRaster", "default_cell_size", "MAX_CELLS_PER_AXIS"]

#: The raster has at most this many cells along its longer axis.
MAX_CELLS_PER_AXIS = 4096
_SQRT2 = math.sqrt(2.0)


#: Cells along the longer axis at least (finer where the clearance asks for it).
BASE_CELLS_PER_AXIS = 1024


def default_cell_size(extent: float, clearance: float) -> float:
    """H = min(clearance/3, extent/1024), at least extent/MAX_CELLS_PER_AXIS.

    The raster's conservatism is about 2√2 h at a wall, so h must be small beside the
    passages the domains have to fit through, not only beside the clearance: with
    h = c/3 a 16 cm passage of a TurtleBot map (c = 0.1 m) lost 9 cm to it and the
    fitting fell back to the exact bound for minutes. A million cells take a few
    megabytes and a fraction of a second to build.
    """
    h = min(clearance / 3.0, extent / BASE_CELLS_PER_AXIS) if clearance > 0 \
        else extent / BASE_CELLS_PER_AXIS
    return float(max(h, extent / MAX_CELLS_PER_AXIS))


@numba.njit(cache=True)
def _mark_segments(occ, x0, y0, h, ax, ay, bx, by, radius):
    ny, nx = occ.shape
    r2 = radius * radius
    for s in range(ax.shape[0]):
        lo_x = min(ax[s], bx[s]) - radius
        hi_x = max(ax[s], bx[s]) + radius
        lo_y = min(ay[s], by[s]) - radius
        hi_y = max(ay[s], by[s]) + radius
        i0 = max(0, int(math.floor((lo_x - x0) / h - 0.5)))
        i1 = min(nx - 1, int(math.ceil((hi_x - x0) / h - 0.5)))
        j0 = max(0, int(math.floor((lo_y - y0) / h - 0.5)))
        j1 = min(ny - 1, int(math.ceil((hi_y - y0) / h - 0.5)))
        ex = bx[s] - ax[s]
        ey = by[s] - ay[s]
        ee = ex * ex + ey * ey
        for j in range(j0, j1 + 1):
            cy = y0 + (j + 0.5) * h
            for i in range(i0, i1 + 1):
                cx = x0 + (i + 0.5) * h
                t = 0.0
                if ee > 0.0:
                    t = ((cx - ax[s]) * ex + (cy - ay[s]) * ey) / ee
                    t = 0.0 if t < 0.0 else (1.0 if t > 1.0 else t)
                dx = cx - ax[s] - t * ex
                dy = cy - ay[s] - t * ey
                if dx * dx + dy * dy <= r2:
                    occ[j, i] = True


@numba.njit(cache=True)
def _mark_disks(occ, x0, y0, h, cx_, cy_, rr):
    ny, nx = occ.shape
    for s in range(cx_.shape[0]):
        r = rr[s]
        i0 = max(0, int(math.floor((cx_[s] - r - x0) / h - 0.5)))
        i1 = min(nx - 1, int(math.ceil((cx_[s] + r - x0) / h - 0.5)))
        j0 = max(0, int(math.floor((cy_[s] - r - y0) / h - 0.5)))
        j1 = min(ny - 1, int(math.ceil((cy_[s] + r - y0) / h - 0.5)))
        for j in range(j0, j1 + 1):
            py = y0 + (j + 0.5) * h - cy_[s]
            for i in range(i0, i1 + 1):
                px = x0 + (i + 0.5) * h - cx_[s]
                if px * px + py * py <= r * r:
                    occ[j, i] = True


@numba.njit(cache=True)
def _bfs_path(ok, si, sj, gi, gj):
    """Cells of a shortest 4-connected path through ``ok`` cells, goal to start order.

    Breadth-first search from (si, sj); returns an ``(n, 2)`` array of (i, j), empty
    when the goal cell is not reached.
    """
    ny, nx = ok.shape
    parent = np.full(ny * nx, -1, dtype=np.int64)
    queue = np.empty(ny * nx, dtype=np.int64)
    start = sj * nx + si
    goal = gj * nx + gi
    parent[start] = start
    queue[0] = start
    head, tail = 0, 1
    di = (1, -1, 0, 0)
    dj = (0, 0, 1, -1)
    while head < tail:
        cur = queue[head]
        head += 1
        if cur == goal:
            break
        ci = cur % nx
        cj = cur // nx
        for k in range(4):
            ni = ci + di[k]
            nj = cj + dj[k]
            if 0 <= ni < nx and 0 <= nj < ny and ok[nj, ni]:
                nxt = nj * nx + ni
                if parent[nxt] < 0:
                    parent[nxt] = cur
                    queue[tail] = nxt
                    tail += 1
    if parent[goal] < 0:
        return np.empty((0, 2), dtype=np.int64)
    n = 1
    cur = goal
    while cur != start:
        cur = parent[cur]
        n += 1
    out = np.empty((n, 2), dtype=np.int64)
    cur = goal
    for k in range(n):
        out[k, 0] = cur % nx
        out[k, 1] = cur // nx
        cur = parent[cur]
    return out


@numba.njit(cache=True)
def _cell_status(dist, band, x0, y0, h, x, y, free_thr, block_thr, band_blocked):
    """1: the point is free, 0: it is not, −1: undecided (see ClearanceRaster)."""
    ny, nx = dist.shape
    i = int(math.floor((x - x0) / h))
    j = int(math.floor((y - y0) / h))
    if i < 0 or j < 0 or i >= nx or j >= ny:
        return 0
    d = dist[j, i]
    if d >= free_thr:
        return 1
    if band[j, i]:
        return 0 if band_blocked else -1
    if d > 0.0 and d < block_thr:
        return 0
    return -1


@numba.njit(cache=True)
def _segment_status(dist, band, x0, y0, h, px, py, qx, qy, free_thr, block_thr,
                    band_blocked):
    """1: every cell the segment meets is certified; 0: a sample is surely blocked."""
    ny, nx = dist.shape
    length = math.sqrt((qx - px) ** 2 + (qy - py) ** 2)
    n = max(2, int(math.ceil(length / (0.5 * h))) + 1)
    free = True
    for k in range(n):
        t = k / (n - 1)
        x = px + t * (qx - px)
        y = py + t * (qy - py)
        if _cell_status(dist, band, x0, y0, h, x, y, free_thr, block_thr,
                        band_blocked) == 0:
            return 0
        if free:
            i = int(math.floor((x - x0) / h))
            j = int(math.floor((y - y0) / h))
            for dj in range(-1, 2):
                for di in range(-1, 2):
                    ii = i + di
                    jj = j + dj
                    if ii < 0 or jj < 0 or ii >= nx or jj >= ny or dist[jj, ii] < free_thr:
                        free = False
    return 1 if free else -1


class ClearanceRaster:
    """Certified clearance of a planar free space on a raster (see the module notes).

    Parameters
    ----------
    lo, hi
        Bounding box of the free space.
    segments
        Obstacle and bounds edges ``(a, b)``, arrays ``(K, 2)``.
    disks
        Disk obstacles ``(centres (J, 2), radii (J,))``.
    seed_point
        A free point (the start): only its free component counts as free.
    cell
        h (default :func:`default_cell_size` of the extent and ``clearance``).
    clearance
        c, used for the default cell size only.
    """

    def __init__(self, lo, hi, segments, disks, seed_point, cell: float | None = None,
                 clearance: float = 0.0):
        from scipy import ndimage

        lo = np.asarray(lo, dtype=float)
        hi = np.asarray(hi, dtype=float)
        extent = float(np.max(hi - lo))
        h = float(cell) if cell is not None else default_cell_size(extent, clearance)
        self.h = h
        self.x0 = float(lo[0] - h)
        self.y0 = float(lo[1] - h)
        self.nx = int(math.ceil((hi[0] - lo[0]) / h)) + 2
        self.ny = int(math.ceil((hi[1] - lo[1]) / h)) + 2
        occ = np.zeros((self.ny, self.nx), dtype=np.bool_)
        occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = True
        band = h / _SQRT2 * (1.0 + 1e-9)
        a, b = segments
        if len(a):
            a = np.ascontiguousarray(a, dtype=float)
            b = np.ascontiguousarray(b, dtype=float)
            _mark_segments(occ, self.x0, self.y0, h, a[:, 0].copy(), a[:, 1].copy(),
                           b[:, 0].copy(), b[:, 1].copy(), band)
        centres, radii = disks
        if len(radii):
            centres = np.ascontiguousarray(centres, dtype=float)
            _mark_disks(occ, self.x0, self.y0, h, centres[:, 0].copy(),
                        centres[:, 1].copy(), np.asarray(radii, dtype=float) + band)
        self.band = occ.copy()
        self.band[0, :] = self.band[-1, :] = self.band[:, 0] = self.band[:, -1] = False
        labels, _ = ndimage.label(~occ)
        si, sj = self.cell_of(np.asarray(seed_point, dtype=float)[None])
        seed_label = 0
        if 0 <= si[0] < self.nx and 0 <= sj[0] < self.ny:
            seed_label = int(labels[sj[0], si[0]])
            if seed_label == 0:  # the seed's own cell is in a band: take a neighbour's
                win = labels[max(0, sj[0] - 1):sj[0] + 2, max(0, si[0] - 1):si[0] + 2]
                nz = win[win > 0]
                seed_label = int(nz.min()) if nz.size else 0
        occ = labels != seed_label if seed_label else np.ones_like(occ)
        self.occupied = occ
        # distance of every cell centre to the nearest occupied centre
        self.distance = ndimage.distance_transform_edt(~occ) * h
        self._rims: dict[float, tuple] = {}
        self._near_memo = None
        self._reach_labels: dict[float, np.ndarray] = {}
        self._sure_labels: dict[float, np.ndarray] = {}

    # -- cells ------------------------------------------------------------------
    def cell_of(self, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Column and row indices of the cells holding points ``(N, 2)``."""
        i = np.floor((pts[:, 0] - self.x0) / self.h).astype(np.int64)
        j = np.floor((pts[:, 1] - self.y0) / self.h).astype(np.int64)
        return i, j

    def certified(self, clearance: float) -> np.ndarray:
        """Cells wholly at distance ≥ ``clearance`` from every obstacle (bool ``(ny, nx)``)."""
        return self.distance - _SQRT2 * self.h >= clearance

    def points_certified(self, pts: np.ndarray, clearance: float) -> np.ndarray:
        """Whether each point lies in a certified cell (then it is free at ``clearance``)."""
        pts = np.atleast_2d(np.asarray(pts, dtype=float))
        i, j = self.cell_of(pts)
        ok = (i >= 0) & (i < self.nx) & (j >= 0) & (j < self.ny)
        out = np.zeros(len(pts), dtype=bool)
        out[ok] = self.distance[j[ok], i[ok]] - _SQRT2 * self.h >= clearance
        return out

    def _thresholds(self, clearance: float) -> tuple[float, float, bool]:
        h2 = _SQRT2 * self.h
        return clearance + h2, clearance - h2, clearance > h2

    def segment_status(self, p, q, clearance: float) -> int:
        """1: [p, q] is free; 0: it is not; −1: undecided (ask the exact pieces).

        Free: every cell the segment meets is certified (samples at spacing ≤ h/2, each
        with its 3×3 block of cells: every point is within h/4 of a sample). Not free:
        some sample is surely blocked — in an edge or disk band cell (all of it within
        √2 h of an obstacle) when c > √2 h, or in a cell with D + √2 h < c (every
        unoccupied centre is within D + h/√2 of an obstacle: its nearest occupied centre
        is a band cell, the straight line to any other occupied cell crossing a band
        first). Compiled.
        """
        free_thr, block_thr, band_blocked = self._thresholds(clearance)
        return int(_segment_status(self.distance, self.band, self.x0, self.y0, self.h,
                                   float(p[0]), float(p[1]), float(q[0]), float(q[1]),
                                   free_thr, block_thr, band_blocked))

    def segment_certified(self, p, q, clearance: float) -> bool:
        """Whether every cell the segment [p, q] meets is certified (then it is free)."""
        return self.segment_status(p, q, clearance) == 1

    def point_status(self, x: float, y: float, clearance: float) -> int:
        """1: the point is free at ``clearance``; 0: it is not; −1: undecided."""
        free_thr, block_thr, band_blocked = self._thresholds(clearance)
        return int(_cell_status(self.distance, self.band, self.x0, self.y0, self.h,
                                float(x), float(y), free_thr, block_thr, band_blocked))

    def point_certified(self, x: float, y: float, clearance: float) -> bool:
        """Single-point :meth:`points_certified` (plain floats; for callbacks)."""
        return self.point_status(x, y, clearance) == 1

    def _same_label(self, labels: np.ndarray, p, q) -> bool:
        """Whether the cells of p and q lie in one nonzero component of ``labels``."""
        i, j = self.cell_of(np.array([np.ravel(p)[:2], np.ravel(q)[:2]], dtype=float))
        inside = (i >= 0) & (i < self.nx) & (j >= 0) & (j < self.ny)
        if not bool(np.all(inside)):
            return False
        a, b = int(labels[j[0], i[0]]), int(labels[j[1], i[1]])
        return a != 0 and a == b

    def may_connect(self, p, q, clearance: float) -> bool:
        """False only if no path free at ``clearance`` joins the points p and q.

        Every point y of a cell with centre x has dist(y, O) ≤ D(x) + √2 h (the nearest
        occupied centre is a band cell, within h/√2 of an obstacle). A path free at c
        therefore only visits cells with D + √2 h ≥ c, consecutive cells sharing an edge
        or a corner: if p's and q's cells are not 8-connected through such cells there
        is no path. Only informative when c > √2 h (otherwise True).
        """
        from scipy import ndimage

        if not clearance > _SQRT2 * self.h:
            return True
        key = round(float(clearance), 12)
        labels = self._reach_labels.get(key)
        if labels is None:
            maybe = self.distance + _SQRT2 * self.h >= clearance
            labels, _ = ndimage.label(maybe, structure=np.ones((3, 3), dtype=bool))
            self._reach_labels[key] = labels
        return self._same_label(labels, p, q)

    def surely_connected(self, p, q, clearance: float) -> bool:
        """True only if a path free at ``clearance`` joins p and q (the raster proves it).

        p's and q's cells certified and 4-connected through certified cells: the polyline
        through their centres stays inside certified cells (two 4-adjacent cells hold the
        segment between their centres), and a certified cell is free at the clearance.
        """
        from scipy import ndimage

        key = round(float(clearance), 12)
        labels = self._sure_labels.get(key)
        if labels is None:
            labels, _ = ndimage.label(self.certified(clearance))
            self._sure_labels[key] = labels
        return self._same_label(labels, p, q)

    def certified_path(self, p, q, clearance: float) -> np.ndarray | None:
        """A polyline from p to q free at ``clearance``, through certified cells, or None.

        The shortest 4-connected chain of certified cells (breadth-first, compiled)
        from p's cell to q's, as p, the cell centres, q: every segment lies in one cell
        or two 4-adjacent certified cells, so it is free (:meth:`surely_connected`).
        """
        if not self.surely_connected(p, q, clearance):
            return None
        p = np.ravel(np.asarray(p, dtype=float))[:2]
        q = np.ravel(np.asarray(q, dtype=float))[:2]
        i, j = self.cell_of(np.array([p, q]))
        cells = _bfs_path(self.certified(clearance), int(i[0]), int(j[0]), int(i[1]),
                          int(j[1]))
        if len(cells) == 0:  # pragma: no cover - surely_connected found the component
            return None
        centres = np.column_stack([self.x0 + (cells[::-1, 0] + 0.5) * self.h,
                                   self.y0 + (cells[::-1, 1] + 0.5) * self.h])
        return np.vstack([p, centres, q])

    # -- the scale bound ----------------------------------------------------------
    def _rim(self, clearance: float):
        key = round(float(clearance), 12)
        if key not in self._rims:
            from scipy import ndimage
            from scipy.spatial import cKDTree

            cert = self.certified(clearance)
            rim = ~cert & ndimage.binary_dilation(cert, structure=np.ones((3, 3), bool))
            jj, ii = np.nonzero(rim)
            pts = np.column_stack([self.x0 + (ii + 0.5) * self.h,
                                   self.y0 + (jj + 0.5) * self.h])
            tree = cKDTree(pts) if len(pts) else None
            self._rims[key] = (pts, tree)
        return self._rims[key]

    def scale_bound(self, z, body: ConvexBody, clearance: float, cap: float = math.inf,
                    floor: float = 0.0) -> float:
        """A rigorous lower bound on the largest ℓ ≤ ``cap`` with z + ℓS free (module notes).

        0 when z's cell is not certified. Rim cells are visited nearest first and the
        search stops once their distance divided by S's radius exceeds the bound; it also
        stops (returning the bound so far) once the bound is below ``floor``.
        """
        z = np.asarray(z, dtype=float).ravel()
        near = self._near(z, clearance)
        if near is None:
            return 0.0
        pts, tree = self._rim(clearance)
        r_in = float(body._inradius)
        slack = self.h / (_SQRT2 * r_in)
        rad = body.radius()
        best = float(cap) + slack
        if tree is None:
            return max(0.0, best - slack)
        k = 64
        while True:
            k = min(k, len(pts))
            dist, w = near(k)
            gam = gauge_lower_bound(body, w)
            best = min(best, float(gam.min()))
            if best - slack < floor or k == len(pts) or dist[-1] / rad >= best:
                break
            k *= 4
        return max(0.0, best - slack)

    def _near(self, z: np.ndarray, clearance: float):
        """The k rim centres nearest z: ``near(k) -> (distances, rim − z)``.

        None if z's cell is not certified. Memoised for the last z and clearance:
        fitting asks about the same goal point for every shape and angle.
        """
        key = (float(z[0]), float(z[1]), round(float(clearance), 12))
        memo = self._near_memo
        if memo is not None and memo[0] == key:
            return memo[1]
        if not bool(self.points_certified(z[None], clearance)[0]):
            fn = None
        else:
            pts, tree = self._rim(clearance)
            got: dict[int, tuple] = {}

            def fn(k: int):
                if k not in got:
                    dist, idx = tree.query(z, k=k)
                    idx = np.atleast_1d(idx)
                    got[k] = (np.atleast_1d(dist), pts[idx] - z)
                return got[k]
        self._near_memo = (key, fn)
        return fn
