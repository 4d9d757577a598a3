"""Report figures with matplotlib's object API on the Agg canvas (no pyplot global state).

Each function returns SVG text; the report writes it beside report.md and inlines it in
report.html, so every figure is rendered once.
"""

from __future__ import annotations

import html
import io
import math

import numpy as np
import shapely
from matplotlib import rc_context
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Circle, Polygon
from matplotlib.ticker import FuncFormatter, MaxNLocator, NullLocator

from ..earth.frame import Origin, to_geodetic, to_local
from ..earth.terrain import terrain_of
from ..earth.terrain.los import DEFAULT_K, ceiling, radars_of, sight
from ..geometry.masking import viewshed
from ..space import nodes as layout

STAGE_STYLE = {
    "coarse": {"color": "#9e9e9e", "ls": "--", "lw": 1.3},
    "convex": {"color": "#1f77b4", "ls": "-.", "lw": 1.3},
    "refined": {"color": "#d62728", "ls": "-", "lw": 2.0},
}
ALGO_COLOR = {"gpso": "#d62728", "pso": "#1f77b4", "ga": "#2ca02c", "cmaes": "#9467bd",
              "de": "#ff7f0e"}


def _svg(fig: Figure) -> str:
    FigureCanvasAgg(fig)
    buf = io.StringIO()
    # Text as text (not glyph paths) keeps the figures small; no metadata block.
    with rc_context({"svg.fonttype": "none", "svg.hashsalt": "hybrid_planner"}):
        # Fixed margins (set per figure) instead of bbox_inches="tight", which draws twice.
        fig.savefig(buf, format="svg",
                    metadata={"Date": None, "Creator": None, "Format": None, "Type": None})
    text = buf.getvalue()
    return text[text.index("<svg"):]  # drop the XML prolog so it can be inlined


def _figure(width: float = 9.6, height: float = 3.6, bottom: float = 0.15) -> tuple[Figure, object]:
    # Wide and short: the report shows each chart at full width, text legible at 1,400 px.
    fig = Figure(figsize=(width, height), dpi=100)
    fig.subplots_adjust(left=0.09, right=0.99, top=0.95, bottom=bottom)
    ax = fig.add_subplot()
    ax.grid(True, alpha=0.3)
    ax.tick_params(labelsize=9)
    return fig, ax


_SUPERSCRIPT = str.maketrans("-0123456789", "⁻⁰¹²³⁴⁵⁶⁷⁸⁹")


def tick_label(value: float, _pos=None) -> str:
    """A log-axis tick as plain text ('0.01', '10⁻⁵', '3×10⁴'): matplotlib's default writes
    mathtext, whose parser costs a fifth of the report's figures."""
    if value == 0 or 1e-3 <= abs(value) < 1e4:
        return f"{value:g}"
    exponent = math.floor(math.log10(abs(value)))
    mantissa = value / 10.0 ** exponent
    power = "10" + str(exponent).translate(_SUPERSCRIPT)
    return power if math.isclose(mantissa, 1) else f"{mantissa:.2g}×{power}"


def _plain_ticks(ax) -> None:
    # Minor ticks on a log axis cost more to lay out than the whole rest of the figure.
    ax.yaxis.set_minor_locator(NullLocator())
    ax.yaxis.set_major_formatter(FuncFormatter(tick_label))


def _log_y(ax) -> None:
    ax.set_yscale("log")
    _plain_ticks(ax)


def track_map(scenario, stages, lower_bound_path=None, tooltips: list[str] | None = None) -> str:
    """The map; with tooltips (one per final waypoint) each waypoint shows its line on hover."""
    fig = Figure(figsize=(8.0, 8.0), dpi=100)
    fig.subplots_adjust(left=0.1, right=0.98, top=0.95, bottom=0.08)
    ax = fig.add_subplot()
    margin = scenario.constraints.clearance_margin
    if scenario.three_d:
        _hillshade(ax, scenario)
    _viewsheds(ax, scenario)
    for t in scenario.threats:
        if t in scenario.sight_radars:  # its range; what it sees: _viewsheds
            ax.add_patch(Circle(t.center, t.radius, fill=False, ec="#b55", lw=0.8, ls="--"))
            ax.annotate(t.name, t.center, ha="center", va="center", fontsize=7, color="#733")
            continue
        ax.add_patch(Circle(t.center, t.radius, fc="#fdd" if t.kind == "radar" else "#fec",
                            ec="#b55", lw=0.8, alpha=0.6 if scenario.three_d else 1.0))
        if margin > 0:
            ax.add_patch(Circle(t.center, t.radius + margin, fill=False, ec="#b55", lw=0.5,
                                ls=":"))
        ax.annotate(t.name, t.center, ha="center", va="center", fontsize=7, color="#733")
    _draw_zones(ax, scenario)
    if lower_bound_path is not None:
        ax.plot(*np.asarray(lower_bound_path).T, color="#2ca02c", lw=0.8, alpha=0.7,
                label="shortest path (bound)")
    for st in stages:
        style = STAGE_STYLE.get(st.name, {})
        ax.plot(*layout.ground(st.nodes).T, marker="o", ms=2.5, label=f"{st.name} J={st.cost:,.0f}", **style)
    refined = stages[-1]
    _seen_segments(ax, scenario, refined.nodes)
    for i, p in enumerate(refined.nodes if tooltips else ()):
        # One artist per waypoint, so that the SVG can carry its data as a hover title.
        ax.plot([p[0]], [p[1]], "o", ms=7, mfc="none", mec="none", gid=f"wp-{i}")
    # Mark the closest approach of the final track to each disc.
    for t in scenario.disc_threats:
        c = np.array(t.center)
        flat = layout.ground(refined.nodes)
        p0, d = flat[:-1], np.diff(flat, axis=0)
        tt = np.clip(((c - p0) * d).sum(1) / np.maximum((d * d).sum(1), 1e-300), 0, 1)
        q = p0 + tt[:, None] * d
        i = int(np.argmin(np.linalg.norm(q - c, axis=1)))
        ax.plot([c[0], q[i, 0]], [c[1], q[i, 1]], color="#555", lw=0.5, alpha=0.6)
    ax.plot(*scenario.start, "k^", ms=8, label="S")
    ax.plot(*scenario.goal, "k*", ms=10, label="T")
    (x0, y0), (x1, y1) = scenario.bounds
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal")
    if scenario.geo is not None:
        _graticule(ax, scenario)
    _scale_bar(ax, (x0, y0, x1, y1))
    ax.set_xlabel("x east, km")
    ax.set_ylabel("y north, km")
    ax.legend(loc="upper left", fontsize=8)
    ax.set_title(f"{scenario.name}: tracks by stage", fontsize=11)
    svg = _svg(fig)
    for i, text in enumerate(tooltips or ()):
        svg = svg.replace(f'<g id="wp-{i}">', f'<g id="wp-{i}" class="wp"><title>{html.escape(text)}</title>', 1)
    return svg


def _viewsheds(ax, scenario) -> None:
    """Each line-of-sight radar's viewshed (SPEC §8): the ground over which it sees a vehicle
    at min_agl (filled) and at max_agl (outlined), from the ceiling raster."""
    if not scenario.sight_radars:
        return

    terrain = terrain_of(scenario)
    alt = scenario.altitude
    for agl, style in ((alt.max_agl, {"fill": False, "ec": "#c33", "lw": 0.6, "ls": "-"}),
                       (alt.min_agl, {"fc": "#e44", "ec": "none", "alpha": 0.35})):
        label = f"seen at {agl:g} m AGL"
        for region in viewshed(scenario, terrain, agl).values():
            for part in getattr(region, "geoms", [region]):
                ax.add_patch(Polygon(np.asarray(part.exterior.coords), closed=True, label=label,
                                     **style))
                label = None  # one legend entry a height


def _seen_segments(ax, scenario, nodes: np.ndarray) -> None:
    """The final track's segments a line-of-sight radar sees (by the audit's proof), drawn
    over it thick and dashed; none when the track is hidden."""
    if not scenario.sight_radars or not layout.has_heights(nodes):
        return

    terrain = terrain_of(scenario)
    k = scenario.terrain.refraction_k or DEFAULT_K
    label = "seen by a radar"
    for p, q in zip(nodes[:-1], nodes[1:]):
        if any(sight(terrain, r, p, q, k, scenario.constraints.los_margin_m).seen_km > 0
               for r in radars_of(scenario, terrain)):
            ax.plot([p[0], q[0]], [p[1], q[1]], color="#e00", lw=3.5, ls="--", label=label,
                    zorder=5)
            label = None


def _hillshade(ax, scenario) -> None:
    """The DEM under the map: hillshade (light from the north-west) and 50/250 m contours."""
    from matplotlib.colors import LightSource

    surface = terrain_of(scenario)
    terrain = surface.grid  # a regular local grid of the DEM, for shading
    voids = getattr(surface, "filled_voids", ())
    if voids:  # heights there are interpolated, not measured: the reader should see where
        ax.plot([v[1] for v in voids], [v[2] for v in voids], "X", ms=7, mfc="#d0d",
                mec="white", mew=0.6, zorder=6, ls="none",
                label=f"filled voids ({sum(v[0] for v in voids):,} px interpolated)")
    h = terrain.heights
    # The raster goes into the SVG as it is (interpolation "none"); ~500 px is as fine as the
    # map shows it.
    stride = max(1, math.ceil(max(h.shape) / 500))
    h = h[::stride, ::stride]
    x0, y0, x1, y1 = terrain.extent
    ls = LightSource(azdeg=315, altdeg=45)
    rgb = ls.shade(h, cmap=_terrain_cmap(), vert_exag=1.0, dx=terrain.dx * 1000 * stride,
                   dy=terrain.dy * 1000 * stride, blend_mode="soft")
    ax.imshow(rgb, origin="lower", extent=(x0, x1, y0, y1), interpolation="none",
              zorder=0, alpha=0.85)
    # Contours from a coarser grid still (~200 nodes a side): their paths are most of the
    # SVG's size, and at this scale the finer wiggles are not legible anyway.
    c = max(1, math.ceil(max(h.shape) / 200))
    h = h[::c, ::c]
    xs = np.linspace(x0, x1, h.shape[1])
    ys = np.linspace(y0, y1, h.shape[0])
    span = float(h.max() - h.min())
    minor = _nice_step(span / 12)
    levels = np.arange(math.floor(h.min() / minor) * minor, h.max() + minor, minor)
    cs = ax.contour(xs, ys, h, levels=levels, colors="#6b5", linewidths=0.3, alpha=0.6, zorder=1)
    ax.clabel(cs, levels[::4], fontsize=6, fmt="%d m")


def _terrain_cmap():
    from matplotlib import colormaps

    return colormaps["gist_earth"]


def elevation_profile(scenario, stage, tooltips: list[str] | None = None) -> str:
    """The terrain along the final track, the track, the band above the terrain, the lowest
    clearance marked (x: distance along the horizontal track); with tooltips (one per node)
    each node shows its line on hover in the HTML report."""
    terrain = terrain_of(scenario)
    alt = scenario.altitude
    flat = layout.ground_legs_km(stage.nodes).sum()
    dist, ground, track = terrain.profile(stage.nodes, step_km=max(flat / 1500, 1e-6))
    fig, ax = _figure(height=3.8)
    ax.fill_between(dist, ground.min() - 20, ground, color="#c9b79c", lw=0, label="terrain")
    ax.fill_between(dist, ground + alt.min_agl, ground + alt.max_agl, color="#9ecae1",
                    alpha=0.35, lw=0, label=f"band {alt.min_agl:g}–{alt.max_agl:g} m AGL")
    ax.plot(dist, track, color="#d62728", lw=1.6, label=f"{stage.name} track")
    _ceiling_line(ax, scenario, terrain, stage.nodes, dist)
    legs, heights = layout.along_km(stage.nodes), layout.heights(stage.nodes)
    ax.plot(legs, heights, "o", color="#d62728", ms=3)
    for i, (d, z) in enumerate(zip(legs, heights) if tooltips else ()):
        ax.plot([d], [z], "o", ms=8, mfc="none", mec="none", gid=f"node-{i}")
    rows = stage.audit.altitudes
    if rows:
        low = min(rows, key=lambda r: r.lowest_agl)
        at = legs[low.segment - 1] + low.lowest_at_km
        z = float(np.interp(at, dist, track))
        # The label sits inside the axes (near either end it was cut off): across, the
        # point's place kept off the edges; up, just under the legend.
        across = min(max(at / float(dist[-1]), 0.18), 0.82) if dist[-1] > 0 else 0.5
        ax.annotate(f"lowest {low.lowest_agl:.1f} m AGL (segment {low.segment})", (at, z),
                    xytext=(across, 0.80), textcoords="axes fraction", ha="center", fontsize=8,
                    bbox={"boxstyle": "round,pad=0.2", "fc": "white", "ec": "#999", "alpha": 0.9},
                    arrowprops={"arrowstyle": "->", "color": "#333", "lw": 0.8})
    ax.set_xlim(0, float(dist[-1]))
    ax.set_ylim(float(ground.min()) - 20, float(max(track.max(), (ground + alt.max_agl).max())) + 30)
    ax.set_xlabel("distance along the track (horizontal), km")
    ax.set_ylabel("altitude, m AMSL")
    ax.legend(fontsize=8, ncol=4, loc="upper left")
    svg = _svg(fig)
    for i, text in enumerate(tooltips or ()):
        svg = svg.replace(f'<g id="node-{i}">',
                          f'<g id="node-{i}" class="wp"><title>{html.escape(text)}</title>', 1)
    return svg


def _ceiling_line(ax, scenario, terrain, nodes: np.ndarray, dist: np.ndarray) -> None:
    """The lowest masking ceiling of the line-of-sight radars above the track (exact, at up
    to 300 points): below it the track is hidden."""
    radars = radars_of(scenario, terrain) if scenario.three_d else ()
    if not radars:
        return
    legs = layout.along_km(nodes)
    at = np.linspace(0.0, float(legs[-1]), 300)
    xy = np.column_stack([np.interp(at, legs, nodes[:, 0]), np.interp(at, legs, nodes[:, 1])])
    k = scenario.terrain.refraction_k or DEFAULT_K
    low = np.full(len(at), np.inf)
    for r in radars:
        near = np.hypot(*(xy - r.center).T) <= r.range_km
        if near.any():
            low[near] = np.minimum(low[near], ceiling(terrain, r, xy[near], k,
                                                      scenario.constraints.los_margin_m))
    shown = np.where(np.isfinite(low), low, np.nan)
    if np.isfinite(shown).any():
        ax.plot(at, shown, color="#7a0177", lw=1.0, ls="--", label="masking ceiling (LOS radars)")


def replan_map(scenario, old_nodes, flown, new_nodes, popups=()) -> str:
    """Old and new tracks on the new scenario's obstacles, the flown part marked."""
    fig = Figure(figsize=(8.0, 8.0), dpi=100)
    fig.subplots_adjust(left=0.1, right=0.98, top=0.95, bottom=0.08)
    ax = fig.add_subplot()
    margin = scenario.constraints.clearance_margin
    for t in scenario.threats:
        new = t.name in popups
        ax.add_patch(Circle(t.center, t.radius, fc="#f9c" if new else "#fdd", ec="#b55", lw=0.8))
        if margin > 0:
            ax.add_patch(Circle(t.center, t.radius + margin, fill=False, ec="#b55", lw=0.5, ls=":"))
        ax.annotate(t.name, t.center, ha="center", va="center", fontsize=7, color="#733")
    _draw_zones(ax, scenario)
    ax.plot(*np.asarray(old_nodes).T, color="#9e9e9e", ls="--", lw=1.3, marker="o", ms=2.5,
            label="previous track")
    if flown is not None and len(flown) > 1:
        ax.plot(*np.asarray(flown).T, color="k", lw=3.0, label="flown")
    ax.plot(*np.asarray(new_nodes).T, color="#d62728", lw=2.0, marker="o", ms=2.5,
            label="new track")
    ax.plot(*new_nodes[0], "ko", ms=7, label="UAV now")
    ax.plot(*scenario.goal, "k*", ms=10, label="T")
    (x0, y0), (x1, y1) = scenario.bounds
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal")
    if scenario.geo is not None:
        _graticule(ax, scenario)
    _scale_bar(ax, (x0, y0, x1, y1))
    ax.set_xlabel("x east, km")
    ax.set_ylabel("y north, km")
    ax.legend(loc="upper left", fontsize=8)
    ax.set_title("re-plan: previous and new track", fontsize=11)
    return _svg(fig)


def _graticule(ax, scenario) -> None:
    """Meridians and parallels (degrees) over the local km frame, labelled at the edges."""
    origin = Origin(*scenario.geo.origin)
    (x0, y0), (x1, y1) = scenario.bounds
    grid = np.array([[x, y] for x in np.linspace(x0, x1, 9) for y in np.linspace(y0, y1, 9)])
    lat, lon = to_geodetic(grid, origin)
    for values, along, label in ((lat, "lat", "N"), (lon, "lon", "E")):
        lo, hi = float(values.min()), float(values.max())
        step = _nice_step((hi - lo) / 5)
        for v in np.arange(math.ceil(lo / step) * step, hi + 1e-12, step):
            other = np.linspace(*(lon.min(), lon.max()) if along == "lat" else (lat.min(), lat.max()), 60)
            la, lo_ = (np.full(60, v), other) if along == "lat" else (other, np.full(60, v))
            pts = to_local(la, lo_, origin)
            ax.plot(pts[:, 0], pts[:, 1], color="#7a8", lw=0.5, alpha=0.7, zorder=0.5)
            inside = (pts[:, 0] >= x0) & (pts[:, 0] <= x1) & (pts[:, 1] >= y0) & (pts[:, 1] <= y1)
            if inside.any():
                k = np.nonzero(inside)[0][0 if along == "lon" else -1]
                text = f"{abs(v):.{max(0, -int(math.floor(math.log10(step))))}f}°" + (
                    label if v >= 0 else ("S" if label == "N" else "W"))
                ax.annotate(text, pts[k], fontsize=7, color="#496", va="bottom",
                            ha="left" if along == "lon" else "right")


def _nice_step(raw: float) -> float:
    exp = 10 ** math.floor(math.log10(max(raw, 1e-9)))
    return next(m * exp for m in (1, 2, 5, 10) if m * exp >= raw)


def _scale_bar(ax, box) -> None:
    x0, y0, x1, y1 = box
    length = _nice_step((x1 - x0) / 6)
    bx, by = x1 - (x1 - x0) * 0.04 - length, y0 + (y1 - y0) * 0.04
    ax.plot([bx, bx + length], [by, by], color="k", lw=3, solid_capstyle="butt")
    ax.annotate(f"{length:g} km", (bx + length / 2, by), xytext=(0, 4), textcoords="offset points",
                ha="center", fontsize=8)


def _draw_zones(ax, scenario) -> None:
    """No-fly zones filled grey-blue, geofences as a green outline; dotted: the margin."""
    margin = scenario.constraints.clearance_margin
    for z in scenario.zones:
        fence = z.inclusion
        style = ({"fill": False, "ec": "#2a7", "lw": 1.2, "ls": "--"} if fence
                 else {"fc": "#dde3f0", "ec": "#557", "lw": 0.8})
        if z.is_circle:
            ax.add_patch(Circle(z.center, z.radius, **style))
            shape = shapely.Point(z.center).buffer(z.radius, quad_segs=32)
        else:
            ax.add_patch(Polygon(np.asarray(z.polygon), closed=True, **style))
            shape = shapely.Polygon(z.polygon)
        if margin > 0:
            ring = shape.buffer(-margin if fence else margin, quad_segs=8)
            for part in getattr(ring, "geoms", [ring]):
                if not part.is_empty:
                    ax.plot(*np.asarray(part.exterior.coords).T, color=style["ec"], lw=0.5, ls=":")
        label_at = shape.representative_point() if not fence else None
        if label_at is not None:
            ax.annotate(z.name, (label_at.x, label_at.y), ha="center", va="center", fontsize=7,
                        color="#335")


def _audit_series(stages, constraint: str, limit: float, limit_label: str, xlabel: str,
                  ylabel: str) -> str:
    """One line per stage of an audited per-instance value ('node 3', 'segment 4', ...)."""
    fig, ax = _figure()
    for st in stages:
        pts = sorted((int(c.item.split()[-1]), c.value) for c in st.audit.checks
                     if c.constraint == constraint)
        if pts:
            ax.plot(*zip(*pts), marker="o", ms=3, label=st.name, **STAGE_STYLE.get(st.name, {}))
    ax.axhline(limit, color="k", lw=1, label=limit_label)
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))  # nodes and segments are whole
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.legend(fontsize=9, ncol=4)
    return _svg(fig)


def turn_angles(scenario, stages) -> str:
    return _audit_series(stages, "max_turn_angle", scenario.constraints.max_turn_angle_deg,
                         "limit", "node", "turn angle, deg")


def segment_lengths(scenario, stages) -> str:
    return _audit_series(stages, "min_segment_length", scenario.constraints.min_segment_length,
                         "l_min", "segment", "length, km")


def clearance(scenario, stages) -> str:
    """Smallest clearance per threat and zone per stage, on an axis that is linear from below
    the worst violation to a few margins (small violations stay visible) and logarithmic above."""
    fig, ax = _figure(bottom=0.3)
    names = [t.name for t in scenario.disc_threats] + [z.name for z in scenario.exclusions]
    if scenario.fences:
        names.append(scenario.fences[0].name if len(scenario.fences) == 1 else "geofences")
    x = np.arange(len(names))
    width = 0.8 / max(len(stages), 1)
    margin = scenario.constraints.clearance_margin
    worst = 0.0
    for k, st in enumerate(stages):
        per = {}
        for c in st.audit.checks:
            if c.constraint == "clearance":
                per[c.item.split(" / ", 1)[1]] = c.value
        vals = np.array([per.get(n, math.nan) for n in names])
        pos = x + (k - (len(stages) - 1) / 2) * width
        ax.bar(pos, vals, width, color=STAGE_STYLE.get(st.name, {}).get("color"), label=st.name)
        short = vals < margin - 1e-6
        for px, v in zip(pos[short], vals[short]):  # every violation labelled with its value
            ax.annotate(f"{v:.3g}", (px, v), ha="center", va="top" if v < 0 else "bottom",
                        fontsize=7, color="#b00", rotation=90)
        if np.isfinite(vals).any():
            worst = min(worst, float(np.nanmin(vals)))
    ax.axhline(margin, color="k", lw=1, label="margin")
    ax.axhline(0, color="#b55", lw=0.8)
    ax.set_xticks(x, names, rotation=30, ha="right", fontsize=8)
    ax.set_ylabel("min clearance, km")
    linear = max(4 * margin, 4 * abs(worst), 0.1)
    ax.set_yscale("symlog", linthresh=linear, linscale=2.0)
    ax.set_ylim(bottom=min(-0.2 * linear, 1.3 * worst))
    _plain_ticks(ax)
    ax.legend(fontsize=9, ncol=4)
    return _svg(fig)


def convergence(history: np.ndarray, convergence_generation: int | None = None,
                label: str = "best") -> str:
    """Best F so far as its excess over the final best (log): the approach stays visible even
    when the final best is 99% of the first feasible value."""
    fig, ax = _figure()
    history = np.asarray(history, float)
    final = history[-1]
    excess = (history - final) / abs(final)
    gens = np.arange(1, len(history) + 1)
    floor = 1e-7
    ax.plot(gens, np.maximum(excess, floor), color="#d62728", label=label)
    if convergence_generation:
        ax.axvline(convergence_generation, color="#555", lw=0.8, ls="--",
                   label=f"within 0.1% from generation {convergence_generation}")
    ax.axhline(1e-3, color="#999", lw=0.6)
    _log_y(ax)
    ax.set_xlabel("generation")
    ax.set_ylabel("(best F − final best) / final best")
    ax.legend(fontsize=7)
    return _svg(fig)


def convergence_bands(histories: dict[str, list[np.ndarray]]) -> str:
    """Fig. 4 of the paper anew: median best-so-far per generation with the IQR band, as the
    excess over the best final value of all runs (log), so differences of 0.1% stay visible."""
    fig, ax = _figure(6.4, 3.6)
    best = min(float(h[-1]) for runs in histories.values() for h in runs)
    for name, runs in histories.items():
        length = min(len(h) for h in runs)
        arr = (np.array([h[:length] for h in runs]) - best) / abs(best)
        gens = np.arange(1, length + 1)
        q1, med, q3 = np.maximum(np.percentile(arr, [25, 50, 75], axis=0), 1e-6)
        color = ALGO_COLOR.get(name)
        ax.plot(gens, med, color=color, label=f"{name} median")
        ax.fill_between(gens, q1, q3, color=color, alpha=0.2)
    _log_y(ax)
    ax.set_xlabel("generation")
    ax.set_ylabel("(best F − best of all runs) / best")
    ax.legend(fontsize=7)
    return _svg(fig)


def anytime(runs: dict[str, list[tuple[list[float], list[float]]]], ylabel: str) -> str:
    """Best so far against wall time (log): every run a thin step line, the median over runs
    a thick one, a colour a method."""
    fig, ax = _figure(height=4.0)
    top = max((t[-1] for rs in runs.values() for t, _ in rs if len(t)), default=1.0)
    grid = np.geomspace(top / 1000, top, 200)
    for k, (name, rs) in enumerate(runs.items()):
        color = f"C{k}"
        curves = []
        for times, history in rs:
            best = np.minimum.accumulate(np.asarray(history, float))
            ax.step(times, best, where="post", color=color, lw=0.5, alpha=0.3)
            idx = np.searchsorted(np.asarray(times, float), grid, side="right")
            curves.append(np.where(idx > 0, best[np.maximum(idx - 1, 0)], np.nan))
        if curves:
            stack = np.vstack(curves)
            # The median where at least half the runs have a value (before that: none yet).
            enough = np.isfinite(stack).sum(axis=0) * 2 >= len(stack)
            filled = np.where(np.isfinite(stack), stack, np.inf)
            median = np.where(enough, np.median(filled, axis=0), np.nan)
            ax.plot(grid, median, color=color, lw=2, label=name)
    ax.set_xscale("log")
    ax.set_xlabel("seconds since the run started")
    ax.set_ylabel(ylabel)
    ax.legend(fontsize=9)
    return _svg(fig)


def boxplot(values: dict[str, list[float]], ylabel: str) -> str:
    fig, ax = _figure(6.4, 3.4)
    names = list(values)
    ax.boxplot([values[n] for n in names], tick_labels=names)
    ax.set_ylabel(ylabel)
    return _svg(fig)


def bars(values: dict[str, list[float]], ylabel: str) -> str:
    fig, ax = _figure(6.4, 3.0)
    names = list(values)
    ax.bar(names, [values[n][0] for n in names], color=[ALGO_COLOR.get(n, "#777") for n in names])
    ax.set_ylabel(ylabel)
    ax.set_ylim(0, 1.05)
    return _svg(fig)
