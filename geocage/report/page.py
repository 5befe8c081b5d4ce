"""The HTML map report of a plan: a folium map, a summary table and figures.

``report.html`` is one self-contained file that works offline: the
bathymetry is an inline PNG overlay and every script and style sheet folium
would fetch from a CDN (Leaflet, jQuery, leaflet-measure) is inlined from
``geocage/vendor/`` (see its README for versions and licences). There is no
tile layer; Bootstrap, Font Awesome and awesome-markers are dropped, since the
report draws only circle markers, lines and polygons.

The map layers, each switchable in the layer control: Bathymetry (depth
colours, land and unknown water shaded; legend bottom left), Land,
Contaminated area, Cage (tooltip: length and wall area), Transits, Stations
(popup: vehicle, depth, ETA), Sightings and, for a capturing cage, Capture
sphere. A measure tool gives distances and areas. Below the map: the
figures of ``summary.json``, a table of the vehicles, the seabed profile
along the cage with the stations, and any figures the caller passes.

The map and its layers are drawn in :mod:`geocage.report.map`; this module
holds the page around it, inlines the offline assets and checks the result.
"""

from __future__ import annotations

import base64
import html
import io
import json
import logging
import math
import re
from collections.abc import Mapping
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import shapely
from branca.element import Element, Figure, MacroElement
from folium.template import Template
from matplotlib.figure import Figure as MplFigure
from matplotlib.patches import Ellipse

from geocage.errors import CRSError
from geocage.export import plan_feature_collection, write_atomic
from geocage.model import Plan
from geocage.report.map import CMAP_LOW as CMAP_LOW
from geocage.report.map import COLOURS, build_map, hms
from geocage.report.map import DEPTH_CMAP as DEPTH_CMAP
from geocage.report.map import LAND_RGBA as LAND_RGBA
from geocage.report.map import MAX_OVERLAY_PIXELS as MAX_OVERLAY_PIXELS
from geocage.report.map import UNKNOWN_RGBA as UNKNOWN_RGBA
from geocage.report.map import bathymetry_overlay as bathymetry_overlay
from geocage.terrain.read import Terrain

__all__ = ["depth_profile_figure", "report_html", "write_report"]

logger = logging.getLogger(__name__)


# folium resource name -> vendored file; None drops the resource.
_ASSETS: dict[str, str | None] = {
    "leaflet_css": "leaflet/leaflet.css",
    "leaflet": "leaflet/leaflet.js",
    "jquery": "jquery/jquery.slim.min.js",
    "leaflet_measure_css": "leaflet-measure/leaflet-measure.css",
    "leaflet_measure_js": "leaflet-measure/leaflet-measure.min.js",
    "bootstrap": None,
    "bootstrap_css": None,
    "glyphicons_css": None,
    "awesome_markers": None,
    "awesome_markers_css": None,
    "awesome_markers_font_css": None,
    "awesome_rotate_css": None,
}


# ---------------------------------------------------------------- offline assets


def _vendor_text(relative: str) -> str:
    """A vendored JS or CSS file, ready to inline (no source maps, images as data URIs)."""
    folder = resources.files("geocage") / "vendor"
    text = (folder / relative).read_text(encoding="utf-8")
    text = re.sub(r"(//|/\*)# sourceMappingURL=\S+( \*/)?", "", text)
    base = relative.rsplit("/", 1)[0]

    def data_uri(match: re.Match[str]) -> str:
        raw = (folder / base / match.group(1)).read_bytes()
        return f"url(data:image/png;base64,{base64.b64encode(raw).decode('ascii')})"

    text = re.sub(r"url\((images/[\w@.-]+\.png)\)", data_uri, text)
    if "</script" in text.lower() or "</style" in text.lower():
        msg = f"vendored {relative} cannot be inlined: it closes its own tag"
        raise RuntimeError(msg)
    return text


def _leaflet_icon_script() -> str:
    """Point Leaflet's default marker icon at data URIs (it would load marker-icon.png beside the page)."""
    folder = resources.files("geocage") / "vendor" / "leaflet" / "images"

    def uri(name: str) -> str:
        return "data:image/png;base64," + base64.b64encode((folder / name).read_bytes()).decode("ascii")

    options = {
        "iconUrl": uri("marker-icon.png"),
        "iconRetinaUrl": uri("marker-icon-2x.png"),
        "shadowUrl": uri("marker-shadow.png"),
    }
    return f"L.Icon.Default.imagePath = ''; L.Icon.Default.mergeOptions({json.dumps(options)});"


def _walk(element: Any):
    yield element
    for child in list(getattr(element, "_children", {}).values()):
        yield from _walk(child)


def _inline_assets(root: Figure) -> None:
    """Replace folium's CDN links by inline copies of the vendored files."""
    needed: set[str] = set()
    for element in _walk(root):
        for attr in ("default_js", "default_css"):
            for name, url in getattr(element, attr, ()) or ():
                if name not in _ASSETS:
                    msg = f"report element {type(element).__name__} needs {url}; vendor it in geocage/vendor"
                    raise RuntimeError(msg)
                needed.add(name)
            if hasattr(element, attr):
                setattr(element, attr, [])
    for name, relative in _ASSETS.items():  # dict order: CSS and Leaflet before plugins
        if relative is None or name not in needed:
            continue
        tag = "style" if relative.endswith(".css") else "script"
        code = _vendor_text(relative) + ("\n" + _leaflet_icon_script() if name == "leaflet" else "")
        root.header.add_child(Element(f"<{tag}>{code}</{tag}>"), name=name)


# ---------------------------------------------------------------- page


class _Page(MacroElement):
    """Static HTML rendered after the map's own div (a child renders after its parent)."""

    _template = Template("""
        {% macro header(this, kwargs) %}{{ this.css }}{% endmacro %}
        {% macro html(this, kwargs) %}{{ this.content }}{% endmacro %}
    """)

    def __init__(self, content: str, css: str) -> None:
        super().__init__()
        self._name = "Page"
        self.content = content
        self.css = css


# ---------------------------------------------------------------- figures and tables


def _profile_parts(plan: Plan) -> list[shapely.LineString]:
    lines = plan.cage_lines
    parts = list(lines.geoms) if hasattr(lines, "geoms") else [lines]
    return [p for p in parts if not p.is_empty and p.length > 0]


def depth_profile_figure(plan: Plan, terrain: Terrain, *, spacing_m: float | None = None) -> MplFigure:
    """The seabed along the cage wall with each station's sensor disc.

    The cage lines are sampled every ``spacing_m`` (default half a cell) and
    the depth is :meth:`Terrain.depth_at`. Parts of a MultiLineString are laid
    end to end, separated by dotted lines (where the wall rests on land).
    A station is drawn at its depth and distance along the part nearest to
    it, with its sensor disc (radius ``sensor_range_m``, to scale) when it
    lies within that range of the line.
    """
    spacing = spacing_m or terrain.cell_size_m / 2
    plan = next((p for p in plan.phases if p.cage_type == "containing"), plan)  # the wall, if any
    fig = MplFigure(figsize=(9.5, 3.4), layout="constrained")
    ax = fig.add_subplot()
    parts, offsets, offset = _profile_parts(plan), [], 0.0
    deepest = max([s.depth_m for s in plan.stations], default=1.0)
    for i, part in enumerate(parts):
        d = np.linspace(0.0, part.length, max(2, math.ceil(part.length / spacing) + 1))
        pts = shapely.line_interpolate_point(part, d)
        depth = terrain.depth_at(shapely.get_x(pts), shapely.get_y(pts))
        deepest = max(deepest, float(np.nanmax(depth)) if np.isfinite(depth).any() else 0.0)
        ax.plot(offset + d, depth, color="#6b4f2a", lw=1.5, label="seabed" if i == 0 else None)
        ax.fill_between(offset + d, depth, 1e6, color="#decba4", alpha=0.8, lw=0)
        if i:
            ax.axvline(offset, color="0.4", ls=":", lw=1)
        offsets.append(offset)
        offset += part.length
    drawn = 0
    for s in sorted(plan.stations, key=lambda s: s.auv_id):
        point = shapely.Point(s.x_m, s.y_m)
        distances = [part.distance(point) for part in parts]
        if not distances or min(distances) > s.sensor_range_m:
            continue
        k = int(np.argmin(distances))
        along = offsets[k] + parts[k].project(point)
        ax.add_patch(
            Ellipse(
                (along, s.depth_m),
                2 * s.sensor_range_m,
                2 * s.sensor_range_m,
                facecolor=(0.12, 0.62, 1.0, 0.10),
                edgecolor=(0.0, 0.23, 0.44, 0.7),
                lw=0.8,
                label="sensor disc (to scale)" if not drawn else None,
            )
        )
        ax.plot(
            along,
            s.depth_m,
            "o",
            color=COLOURS["station"],
            mec="#003b6f",
            label="station" if not drawn else None,
        )
        drawn += 1
        ax.annotate(
            f"AUV {s.auv_id}", (along, s.depth_m), xytext=(4, -10), textcoords="offset points", fontsize=8
        )
    ax.set_xlim(0, max(offset, 1.0))
    ax.set_ylim(deepest * 1.1 + 1.0, 0.0)
    ax.set_xlabel("distance along the cage (m)")
    ax.set_ylabel("depth (m)")
    ax.set_title(f"Seabed along the {plan.cage_type} cage, stations and sensor discs", fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right", fontsize=8, framealpha=0.9)
    return fig


def _png_data_uri(figure: MplFigure | bytes) -> str:
    if isinstance(figure, bytes):
        raw = figure
    else:
        buf = io.BytesIO()
        figure.savefig(buf, format="png", dpi=110)
        raw = buf.getvalue()
    return "data:image/png;base64," + base64.b64encode(raw).decode("ascii")


def _format_value(value: Any) -> str:
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return "–" if not math.isfinite(value) else f"{value:,.1f}"
    if isinstance(value, int):
        return f"{value:,d}"
    if isinstance(value, (dict, list)):
        return f"<code>{html.escape(json.dumps(value, default=str))}</code>"
    return html.escape(str(value))


def _tables_html(plan: Plan) -> str:
    rows = "".join(
        f"<tr><th><code>{html.escape(str(k))}</code></th><td>{_format_value(v)}</td></tr>"
        for k, v in plan.summary.items()
    )
    transit = {t.auv_id: t for t in plan.transits}
    vehicles = "".join(
        f"<tr><td>{s.auv_id}</td><td>{s.depth_m:.1f}</td><td>{hms(s.eta_s)}</td>"
        f"<td>{s.sensor_range_m:,.0f}</td>"
        f"<td>{transit[s.auv_id].length_m:,.0f}</td></tr>"
        if s.auv_id in transit
        else f"<tr><td>{s.auv_id}</td><td>{s.depth_m:.1f}</td><td>{hms(s.eta_s)}</td>"
        f"<td>{s.sensor_range_m:,.0f}</td><td>–</td></tr>"
        for s in sorted(plan.stations, key=lambda s: s.auv_id)
    )
    return (
        "<div class='geocage-tables'><table class='geocage-summary'><caption>Summary "
        "(summary.json)</caption>" + rows + "</table>"
        "<table class='geocage-vehicles'><caption>Vehicles</caption><tr><th>AUV</th><th>depth (m)</th>"
        "<th>ETA (h:mm:ss)</th><th>sensor range (m)</th><th>transit (m)</th></tr>"
        + vehicles
        + "</table></div>"
    )


_PAGE_CSS = """<style>
  body {font-family: system-ui, sans-serif; color: #222;}
  .geocage-page {padding: 12px 20px 40px;}
  .geocage-page h1 {font-size: 1.3rem; margin: 0.3rem 0 0.8rem;}
  .geocage-tables {display: flex; flex-wrap: wrap; gap: 24px; align-items: flex-start;}
  .geocage-page table {border-collapse: collapse; font-size: 0.9rem;}
  .geocage-page caption {text-align: left; font-weight: 600; padding-bottom: 4px;}
  .geocage-page th, .geocage-page td {border-bottom: 1px solid #ddd; padding: 3px 10px; text-align: left;}
  .geocage-page td {font-variant-numeric: tabular-nums;}
  .geocage-page figure {margin: 18px 0 0;}
  .geocage-page figure img {max-width: 100%; border: 1px solid #ddd;}
  .geocage-page figcaption {font-size: 0.85rem; color: #555;}
</style>"""


def _page_html(
    plan: Plan, terrain: Terrain, title: str, figures: Mapping[str, MplFigure | bytes] | None
) -> str:
    all_figures: dict[str, MplFigure | bytes] = {}
    if _profile_parts(plan):
        all_figures["Seabed along the cage wall"] = depth_profile_figure(plan, terrain)
    all_figures.update(figures or {})
    blocks = "".join(
        f"<figure><img alt='{html.escape(name)}' src='{_png_data_uri(fig)}'>"
        f"<figcaption>{html.escape(name)}</figcaption></figure>"
        for name, fig in all_figures.items()
    )
    return f"<div class='geocage-page'><h1>{html.escape(title)}</h1>{_tables_html(plan)}{blocks}</div>"


def report_html(
    plan: Plan, terrain: Terrain, *, figures: Mapping[str, MplFigure | bytes] | None = None
) -> str:
    """The report as one offline HTML document (see the module docstring).

    Parameters
    ----------
    plan : Plan
    terrain : Terrain
        The terrain the plan was made on (same CRS), drawn as the base layer.
    figures : mapping of caption -> matplotlib Figure or PNG bytes, optional
        Extra figures shown below the depth profile (e.g. cage radius against N).

    Raises
    ------
    CRSError
        If the plan and the terrain are in different CRSs.
    """
    if plan.crs != terrain.crs:
        msg = (
            f"plan CRS {plan.crs.to_string()} differs from terrain CRS {terrain.crs.to_string()}; "
            "report a plan on the terrain it was made on"
        )
        raise CRSError(msg)
    title = f"geocage {plan.cage_type} plan — {terrain.source}"
    fc = plan_feature_collection(plan)
    root, m = build_map(plan, terrain, fc, title)
    _Page(_page_html(plan, terrain, title, figures), _PAGE_CSS).add_to(m)
    _inline_assets(root)
    text = root.render()
    remote = re.search(r"<script[^>]*\bsrc=|<link[^>]*\bhref=|\bsrc=['\"]?(https?:)?//", text)
    if remote:
        msg = f"report would load a file from the network: {text[remote.start() : remote.start() + 120]}"
        raise RuntimeError(msg)
    return text


def write_report(
    plan: Plan, terrain: Terrain, path: Path | str, *, figures: Mapping[str, MplFigure | bytes] | None = None
) -> Path:
    """Write ``report.html`` (see :func:`report_html`); returns the path."""
    text = report_html(plan, terrain, figures=figures)
    out = write_atomic(path, text)
    logger.info("wrote %s: %.1f MB", out, len(text.encode("utf-8")) / 1e6)
    return out
