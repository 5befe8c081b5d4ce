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
holds the page around it and checks the result; :mod:`geocage.report.offline`
inlines the offline assets.
"""

from __future__ import annotations

import html
import logging
import re
from collections.abc import Mapping
from pathlib import Path

from branca.element import Element
from matplotlib.figure import Figure as MplFigure

from geocage.errors import CRSError
from geocage.export import plan_feature_collection, write_atomic
from geocage.model import Plan
from geocage.report.figures import depth_profile_figure, search_figure, timeline_figure, wall_phase
from geocage.report.map import CMAP_LOW as CMAP_LOW
from geocage.report.map import COLOURS as COLOURS
from geocage.report.map import DEPTH_CMAP as DEPTH_CMAP
from geocage.report.map import LAND_RGBA as LAND_RGBA
from geocage.report.map import MAX_OVERLAY_PIXELS as MAX_OVERLAY_PIXELS
from geocage.report.map import UNKNOWN_RGBA as UNKNOWN_RGBA
from geocage.report.map import bathymetry_overlay as bathymetry_overlay
from geocage.report.map import build_map
from geocage.report.offline import StaticHtml, inline_assets, png_data_uri
from geocage.report.tables import cannot_close as cannot_close
from geocage.report.tables import header_html, tables_html
from geocage.terrain.read import Terrain

__all__ = ["cannot_close", "depth_profile_figure", "report_figures", "report_html", "write_report"]

logger = logging.getLogger(__name__)


_PAGE_CSS = """<style>
  body {font-family: system-ui, sans-serif; color: #222; margin: 0;}
  .geocage-top {padding: 10px 20px 8px; display: flex; flex-wrap: wrap; gap: 6px 28px; align-items: center;}
  .geocage-top h1 {font-size: 1.15rem; margin: 0; width: 100%;}
  .geocage-decision {padding: 6px 12px; border-radius: 4px; border-left: 6px solid #2e7d32;
                     background: #eef7ee; max-width: 60rem;}
  .geocage-decision.geocage-red {border-left-color: #c62828; background: #fdecea; color: #8e0000;}
  .geocage-headline {font-size: 1.15rem; font-weight: 700;}
  .geocage-red .geocage-headline {color: #c62828;}
  .geocage-warning {color: #8a5a00; background: #fff4d6; padding: 0 4px; border-radius: 3px;}
  .geocage-keyfigures th {font-weight: 600;}
  .geocage-page {padding: 12px 20px 40px;}
  .geocage-tables {display: flex; flex-wrap: wrap; gap: 24px; align-items: flex-start; margin-top: 14px;}
  table.geocage-keyfigures, .geocage-page table {border-collapse: collapse; font-size: 0.9rem;}
  .geocage-page caption, .geocage-page summary {text-align: left; font-weight: 600; padding-bottom: 4px;}
  .geocage-keyfigures th, .geocage-keyfigures td,
  .geocage-page th, .geocage-page td {border-bottom: 1px solid #ddd; padding: 3px 10px; text-align: left;
                                       vertical-align: top;}
  .geocage-page td {font-variant-numeric: tabular-nums;}
  .geocage-page table.geocage-nested {font-size: 0.8rem;}
  .geocage-page table.geocage-nested th, .geocage-page table.geocage-nested td {padding: 1px 6px;}
  .geocage-sha {font-size: 0.75rem; word-break: break-all;}
  .geocage-chosen {background: #e3f2e3; font-weight: 600;}
  .geocage-note {font-size: 0.8rem; color: #555; max-width: 38rem;}
  .geocage-not-a-mission summary {color: #8e0000; cursor: pointer;}
  .geocage-page figure {margin: 18px 0 0;}
  .geocage-page figure img {max-width: 100%; border: 1px solid #ddd;}
  .geocage-page figcaption {font-size: 0.85rem; color: #555;}
</style>"""


def report_figures(plan: Plan, terrain: Terrain) -> dict[str, MplFigure]:
    """The report's own figures by caption: seabed profile, design-time search, timeline."""
    out: dict[str, MplFigure] = {}
    if any(
        p.length > 0 for p in getattr(wall_phase(plan).cage_lines, "geoms", [wall_phase(plan).cage_lines])
    ):
        out["Seabed along the cage wall"] = depth_profile_figure(plan, terrain)
    search = search_figure(plan.summary)
    if search is not None:
        out["Design-time search"] = search
    timeline = timeline_figure(plan, terrain)
    if timeline is not None:
        out["Timeline: vehicles against the entity"] = timeline
    return out


def _page_html(plan: Plan, terrain: Terrain, figures: Mapping[str, MplFigure | bytes] | None) -> str:
    all_figures: dict[str, MplFigure | bytes] = {**report_figures(plan, terrain), **(figures or {})}
    blocks = "".join(
        f"<figure><img alt='{html.escape(name)}' src='{png_data_uri(fig)}'>"
        f"<figcaption>{html.escape(name)}</figcaption></figure>"
        for name, fig in all_figures.items()
    )
    return f"<div class='geocage-page'>{tables_html(plan)}{blocks}</div>"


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
    StaticHtml(_page_html(plan, terrain, figures), _PAGE_CSS).add_to(m)
    top = f"<div class='geocage-top'><h1>{html.escape(title)}</h1>{header_html(plan)}</div>"
    root.html.add_child(Element(top), name="geocage_header")  # before the map's div, added at render
    inline_assets(root)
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
    logger.debug("wrote %s: %.1f MB", out, len(text.encode("utf-8")) / 1e6)
    return out
