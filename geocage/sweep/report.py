"""``report.html`` of a sweep: the AUVs needed over the bathymetry, the bases and the curve.

One offline page like the plan report (:mod:`geocage.report`): the
bathymetry as an inline overlay, every script inlined from
``geocage/vendor/``, no tiles. Layers: Bathymetry, AUVs needed (a circle per
candidate coloured by the count, grey where no cage exists; tooltip with the
figures or the reason), Bases. Below the map: the sweep's counts and the
curve "fraction of the water cageable with at most K AUVs". Element ids are
numbered, not random, so the same sweep writes the same page.
"""

from __future__ import annotations

import html
import logging
from pathlib import Path
from typing import Any

import folium
from branca.element import Figure
from matplotlib import colormaps
from matplotlib.figure import Figure as MplFigure

from geocage.export.geojson import write_atomic
from geocage.report.map import bathymetry_overlay
from geocage.report.offline import StaticHtml, inline_assets, png_data_uri, walk_elements
from geocage.sweep.candidates import Candidates
from geocage.sweep.sizing import SweepContext

__all__ = ["curve_figure", "sweep_report_html", "write_sweep_report"]

logger = logging.getLogger(__name__)

_NO_CAGE = "#7f7f7f"
_CSS = """<style>
  body {font-family: system-ui, sans-serif; color: #222;}
  .geocage-page {padding: 12px 20px 40px;}
  .geocage-page h1 {font-size: 1.3rem;}
  .geocage-page table {border-collapse: collapse; font-size: 0.9rem;}
  .geocage-page th, .geocage-page td {border-bottom: 1px solid #ddd; padding: 3px 10px; text-align: left;}
  .geocage-page figure img {max-width: 100%; border: 1px solid #ddd;}
</style>"""


def curve_figure(summary: dict[str, Any]) -> MplFigure:
    """Fraction of the water cageable with at most K AUVs, as a step plot."""
    fig = MplFigure(figsize=(6.0, 3.2), dpi=100)
    ax = fig.add_subplot()
    curve = summary.get("cageable_curve") or []
    if curve:
        k = [c["auvs"] for c in curve]
        f = [100.0 * c["fraction"] for c in curve]
        ax.step(k, f, where="post", color="#1f77b4")
        ax.set_xlim(0, max(k) + 1)
    ax.set_ylim(0, 100)
    ax.set_xlabel("AUVs K")
    ax.set_ylabel("water cageable with ≤ K AUVs (%)")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    return fig


def _colour(value: int, top: int) -> str:
    r, g, b, _ = colormaps["viridis_r"](value / max(top, 1))
    return f"#{int(255 * r):02x}{int(255 * g):02x}{int(255 * b):02x}"


def _tooltip(row: dict[str, Any]) -> str:
    if row["status"] == "cageable":
        return f"{row['auvs_needed']} AUVs, wall {row['wall_area_m2']:,.0f} m², margin " + (
            f"{row['margin_s']:,.0f} s" if row["margin_s"] is not None else "∞"
        )
    return html.escape(f"{row['status']}: {row['reason']}")[:300]


def sweep_report_html(
    ctx: SweepContext, candidates: Candidates, rows: list[dict[str, Any]], summary: dict[str, Any]
) -> str:
    """The sweep report as one offline HTML document (see the module notes)."""
    root = Figure(title=f"geocage sweep — {ctx.terrain.source}")
    m = folium.Map(tiles=None, control_scale=True, height="75vh", width="100%", zoom_snap=0.25)
    root.add_child(m)
    url, bounds, _ = bathymetry_overlay(ctx.terrain)
    folium.raster_layers.ImageOverlay(
        url, bounds=bounds, name="Bathymetry", opacity=0.9, interactive=False, zindex=1
    ).add_to(m)
    heat = folium.FeatureGroup(name="AUVs needed").add_to(m)
    top = summary.get("auvs_needed_max") or 1
    radius_px = 5 if len(rows) < 2000 else 3
    for row in rows:
        if row["status"] == "skipped":
            continue
        colour = _colour(row["auvs_needed"], top) if row["status"] == "cageable" else _NO_CAGE
        folium.CircleMarker(
            (row["lat"], row["lon"]),
            radius=radius_px,
            weight=0,
            fill=True,
            fill_color=colour,
            fill_opacity=0.85,
            tooltip=_tooltip(row),
        ).add_to(heat)
    bases = folium.FeatureGroup(name="Bases").add_to(m)
    for i, p in enumerate(ctx.config.fleet.starts):
        folium.CircleMarker(
            (p.lat, p.lon),
            radius=6,
            color="#d62728",
            weight=2,
            fill=True,
            fill_color="#ffffff",
            fill_opacity=1.0,
            tooltip=f"base {i}",
        ).add_to(bases)
    folium.LayerControl(collapsed=False).add_to(m)
    m.fit_bounds(bounds)
    stats = "".join(
        f"<tr><th>{html.escape(k)}</th><td>{html.escape(str(summary.get(k)))}</td></tr>"
        for k in (
            "complete",
            "candidates",
            "done",
            "cageable",
            "no_cage",
            "skipped",
            "auvs_needed_min",
            "auvs_needed_max",
            "spacing_m",
            "max_vehicles_per_base",
            "deploy_delay_s",
        )
    )
    legend = f"colour: AUVs needed, from 0 (yellow) to {top} (purple); grey: no reachable cage"
    page = (
        "<div class='geocage-page'><h1>AUVs needed for a sighting anywhere in "
        f"{html.escape(ctx.config.name)}</h1><p>{legend}</p><table>{stats}</table><figure><img alt='curve' "
        f"src='{png_data_uri(curve_figure(summary))}'><figcaption>Fraction of the water cageable with "
        "at most K AUVs</figcaption></figure></div>"
    )
    StaticHtml(page, _CSS).add_to(m)
    inline_assets(root)
    for i, element in enumerate(walk_elements(root)):  # deterministic ids: the same sweep, the same page
        element._id = f"{i:032x}"
    return root.render()


def write_sweep_report(
    ctx: SweepContext, candidates: Candidates, rows: list[dict[str, Any]], summary: dict[str, Any], path: Path
) -> Path:
    """Write ``report.html`` (see :func:`sweep_report_html`); returns the path."""
    return write_atomic(path, sweep_report_html(ctx, candidates, rows, summary))
