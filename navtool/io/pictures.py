"""Pictures of tables, plans and certificates (matplotlib, Agg backend, atomic files)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from navtool.io.atomic import atomic_write

__all__ = ["draw_table", "draw_plan", "draw_certificate", "draw_keepout", "label_text"]

_LABEL_CHARS = 80


def label_text(value: object) -> str:
    r"""Text from a file made safe for a matplotlib label.

    Control characters are dropped, ``$`` is escaped (matplotlib would read ``$…$`` as
    mathtext and fail on a malformed formula at draw time), and the text is cut to
    about 80 characters.
    """
    text = "".join(ch for ch in str(value) if ch.isprintable() or ch == " ")
    if len(text) > _LABEL_CHARS:
        text = text[:_LABEL_CHARS] + "…"
    return text.replace("$", r"\$")  # every $ escaped: never mathtext


def _figure(*args, **kwargs):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt, plt.subplots(*args, **kwargs)


def _save(fig, path: str | Path) -> None:
    path = Path(path)
    fmt = path.suffix.lstrip(".") or "png"
    atomic_write(path, lambda p: fig.savefig(p, format=fmt, dpi=130, bbox_inches="tight"))


def draw_table(table, path: str | Path) -> None:
    """Draw g (colour) and the control field (arrows) of a table.

    2-D: the plane; car: the heading slice θ = 0 and the field ∂θ log g at θ = 0;
    1-D: g and d log g/dx against x; 3-D: the slice z = 0.
    """
    leg = table.leg
    plt, (fig, ax) = _figure(figsize=(7, 5))
    dom = leg.domain()
    if leg.dim == 1:
        x = np.linspace(-1, 1, 801)[:, None]
        g, c = table.evaluate(x)
        ax.plot(x[:, 0], g, label="g")
        ax2 = ax.twinx()
        ax2.plot(x[:, 0], np.clip(c[:, 0], -50, 50), color="C1", label="d log g/dx")
        ax.set_xlabel("x (canonical)")
        ax.set_ylabel("g")
        ax2.set_ylabel("d log g / dx (clipped)")
    else:
        a = leg.semi_axes
        xs = np.linspace(-a[0], a[0], 241)
        ys = np.linspace(-a[1], a[1], max(41, int(241 * a[1] / a[0])))
        X, Y = np.meshgrid(xs, ys, indexing="xy")
        pts = np.column_stack([X.ravel(), Y.ravel()])
        if leg.model == "dubins":
            pts3 = np.column_stack([pts, np.zeros(len(pts))])
        elif leg.dim == 3:
            pts3 = np.column_stack([pts, np.zeros(len(pts))])
        else:
            pts3 = pts
        g, c = table.evaluate(pts3)
        im = ax.pcolormesh(X, Y, g.reshape(X.shape), shading="auto", cmap="viridis",
                           vmin=0, vmax=1)
        fig.colorbar(im, ax=ax, label="g")
        b = dom.boundary(400) if leg.dim == 2 else None
        if b is not None:
            ax.plot(*np.vstack([b, b[:1]]).T, "w--", lw=1)
        t = np.linspace(0, 2 * np.pi, 100)
        gc = leg.goal_center
        ax.plot(gc[0] + leg.goal_radius * np.cos(t), gc[1] + leg.goal_radius * np.sin(t), "r-")
        step = max(1, len(xs) // 20)
        sub = (slice(None, None, step), slice(None, None, step))
        inside = dom.contains(pts3[:, : leg.dim] if leg.dim == 3 else pts).reshape(X.shape)
        if leg.model == "dubins":
            C = np.where(inside, c[:, 0].reshape(X.shape), np.nan)
            ax.contour(X, Y, C, levels=9, colors="w", linewidths=0.6)
            ax.set_title(f"{label_text(table.id)}: g and ∂θ log g contours at θ = 0 "
                         f"(κ = {leg.kappa:g})")
        else:
            U = np.where(inside, c[:, 0].reshape(X.shape), np.nan)
            V = np.where(inside, c[:, 1].reshape(X.shape), np.nan)
            norm = np.hypot(U, V)
            norm = np.where(norm > 0, norm, np.nan)
            with np.errstate(invalid="ignore"):
                ax.quiver(X[sub], Y[sub], (U / norm)[sub], (V / norm)[sub], color="w",
                          scale=30)
            ax.set_title(f"{label_text(table.id)}: g and the direction of ∇log g")
        ax.set_aspect("equal")
        ax.set_xlabel("x (canonical)")
        ax.set_ylabel("y (canonical)")
    _save(fig, path)
    plt.close(fig)


def _draw_free_space(ax, free_geometry) -> None:
    if free_geometry is None:
        return
    import shapely

    geoms = getattr(free_geometry, "geoms", [free_geometry])
    minx, miny, maxx, maxy = free_geometry.bounds
    pad = 0.02 * max(maxx - minx, maxy - miny)
    ax.add_patch(_rect(minx - pad, miny - pad, maxx + pad, maxy + pad, "0.35"))
    for g in geoms:
        if isinstance(g, shapely.Polygon):
            ax.fill(*g.exterior.xy, color="white", zorder=1)
            for hole in g.interiors:
                ax.fill(*hole.xy, color="0.35", zorder=1)


def _rect(x0, y0, x1, y1, color):
    from matplotlib.patches import Rectangle

    return Rectangle((x0, y0), x1 - x0, y1 - y0, color=color, zorder=0)


def _plan_dim(plan: dict) -> int:
    return len(plan["legs"][0]["goal"]["center"])


def draw_plan(plan: dict, path: str | Path, free_geometry=None, trajectories=None,
              title: str | None = None) -> None:
    """Draw obstacles, path, waypoints, goal sets and domains (paper Fig. 1–2).

    ``trajectories``: optional list of (K, n) arrays of sample paths to overlay.
    """
    plt, (fig, ax) = _figure(figsize=(8, 6) if _plan_dim(plan) >= 2 else (8, 3))
    _plot_plan(ax, plan, free_geometry, trajectories, title)
    _save(fig, path)
    plt.close(fig)


def _plot_plan(ax, plan: dict, free_geometry, trajectories, title: str | None) -> None:
    """The body of :func:`draw_plan`, on a given axes."""
    from navtool.core.superellipse import Superellipse

    legs = plan["legs"]
    if _plan_dim(plan) == 1:
        for i, leg in enumerate(legs):
            dom = leg["domain"]
            c, a = dom["center"][0], dom["semi_axes"][0]
            ax.plot([c - a, c + a], [i, i], "r--", lw=1.5)
            for key, col in (("start", "tab:green"), ("goal", "tab:blue")):
                b = leg[key]
                ax.plot([b["center"][0] - b["radius"], b["center"][0] + b["radius"]],
                        [i, i], color=col, lw=6, alpha=0.7)
        if trajectories:
            for tr in trajectories:  # x against progress, spread over leg 1's row
                ax.plot(tr[:, 0], np.linspace(-0.4, 0.4, len(tr)), lw=0.5, alpha=0.5)
        ax.set_yticks(range(len(legs)), [f"leg {i + 1}" for i in range(len(legs))])
        ax.set_xlabel("x")
    else:
        _draw_free_space(ax, free_geometry)
        t = np.linspace(0, 2 * np.pi, 100)
        for leg in legs:
            dom = leg["domain"]
            se = Superellipse.make(dom["center"][:2], dom["semi_axes"][:2], dom["exponent"],
                                   angle=dom.get("angle", 0.0))
            b = se.boundary(300)
            ax.plot(*np.vstack([b, b[:1]]).T, "r--", lw=1, zorder=3)
        for leg in legs:
            g = leg["goal"]
            ax.plot(g["center"][0] + g["radius"] * np.cos(t),
                    g["center"][1] + g["radius"] * np.sin(t), "b--", lw=1, zorder=4)
        s = legs[0]["start"]
        ax.plot(s["center"][0] + s["radius"] * np.cos(t), s["center"][1] + s["radius"] * np.sin(t),
                "g--", lw=1, zorder=4)
        if plan.get("path"):
            p = np.asarray(plan["path"], dtype=float)
            ax.plot(p[:, 0], p[:, 1], "-", color="0.5", lw=1, zorder=2, label="OMPL path")
        w = np.asarray(plan["waypoints"], dtype=float)
        ax.plot(w[:, 0], w[:, 1], "kx", ms=7, zorder=5, label="waypoints")
        if trajectories:
            for tr in trajectories:
                ax.plot(tr[:, 0], tr[:, 1], lw=0.6, alpha=0.7, zorder=6)
        ax.set_aspect("equal")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.legend(loc="best", fontsize=8)
    name = label_text(plan.get("mission", {}).get("name", ""))
    ax.set_title(title or f"{name}: {len(legs)} legs")


def draw_certificate(plan: dict, cert: dict, path: str | Path, free_geometry=None,
                     trajectories=None, inputs=None) -> None:
    """Sample paths over the plan (paper Fig. 2/5/6) and input histories (Fig. 3).

    ``inputs``: optional list of (times (K,), inputs (K, m)) for the recorded paths.
    """
    plt, (fig, (a1, a2)) = _figure(1, 2, figsize=(14, 5.5),
                                   gridspec_kw={"width_ratios": [1.4, 1]})
    _plot_plan(a1, plan, free_geometry, trajectories,
               f"certificate: mission lower bound {cert['mission']['lower_bound']:.4f}")
    if inputs:
        for k, (times, u) in enumerate(inputs[:3]):
            u = np.atleast_2d(np.asarray(u))
            if u.shape[0] != len(times):
                u = u.T
            for j in range(u.shape[1]):
                a2.plot(times, u[:, j], lw=0.8, label=f"path {k + 1}, u{j + 1}")
        a2.set_xlabel("time [s]")
        a2.set_ylabel("input")
        a2.legend(fontsize=7)
        a2.set_title("input histories (paper Fig. 3)")
    else:
        a2.axis("off")
    _save(fig, path)
    plt.close(fig)


def draw_keepout(plan: dict, mask, path: str | Path, occupancy=None,
                 title: str | None = None) -> None:
    """A Nav2 keepout mask over its map: map cells in grey, lethal mask cells in red.

    Parameters
    ----------
    plan
        The plan (its waypoints and domains are drawn on top).
    mask
        The mask as an :class:`~navtool.io.maps.OccupancyGrid` (100 lethal, 0 free).
    path
        Image file to write.
    occupancy
        The mission's map (an OccupancyGrid on the same grid), or ``None``.
    """
    from matplotlib.colors import ListedColormap

    from navtool.core.superellipse import Superellipse

    plt, (fig, ax) = _figure(figsize=(7, 6.5))
    ox, oy = mask.origin[0], mask.origin[1]
    extent = (ox, ox + mask.cols * mask.resolution, oy, oy + mask.rows * mask.resolution)
    if occupancy is not None:
        shade = np.select([occupancy.data == 0, occupancy.data == 100], [1.0, 0.0], 0.75)
        ax.imshow(shade, origin="lower", extent=extent, cmap="gray", vmin=0, vmax=1,
                  interpolation="nearest", zorder=0)
    lethal = np.where(mask.data == 100, 1.0, np.nan)
    ax.imshow(lethal, origin="lower", extent=extent, cmap=ListedColormap(["tab:red"]),
              alpha=0.35, interpolation="nearest", zorder=1)
    for leg in plan["legs"]:
        dom = leg["domain"]
        se = Superellipse.make(dom["center"], dom["semi_axes"], dom["exponent"],
                               angle=dom.get("angle", 0.0))
        b = se.boundary(300)
        ax.plot(*np.vstack([b, b[:1]]).T, "-", color="darkred", lw=0.8, zorder=2)
    w = np.asarray(plan["waypoints"], dtype=float)
    ax.plot(w[:, 0], w[:, 1], "k.-", ms=6, lw=1, zorder=3, label="waypoints")
    if occupancy is not None and np.any(occupancy.data != -1):
        # zoom on the mapped (not unknown) part of the map
        rows, cols = np.nonzero(occupancy.data != -1)
        pad = 0.05 * max(np.ptp(rows), np.ptp(cols)) + 2
        lo = occupancy.to_world(np.array([[cols.min() - pad, rows.min() - pad]]))[0]
        hi = occupancy.to_world(np.array([[cols.max() + 1 + pad, rows.max() + 1 + pad]]))[0]
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.legend(loc="lower right", fontsize=8)
    ax.set_title(title or "keepout mask (red: lethal) over the map")
    _save(fig, path)
    plt.close(fig)
