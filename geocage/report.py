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

import folium
import numpy as np
import rasterio.features
import shapely
from affine import Affine
from branca.element import Element, Figure, MacroElement
from folium.plugins import MeasureControl
from folium.template import Template
from matplotlib import colormaps
from matplotlib.figure import Figure as MplFigure
from matplotlib.image import imsave
from matplotlib.patches import Ellipse
from pyproj import Transformer
from rasterio.warp import Resampling, calculate_default_transform, reproject, transform_bounds

from geocage import export
from geocage.errors import CRSError
from geocage.model import Plan
from geocage.terrain import Terrain

__all__ = ["depth_profile_figure", "report_html", "write_report"]

logger = logging.getLogger(__name__)

LAND_RGBA = (222, 203, 164, 255)
UNKNOWN_RGBA = (150, 150, 150, 140)
DEPTH_CMAP = "Blues"
CMAP_LOW = 0.15  # the shallowest water is a light blue, not white
MAX_OVERLAY_PIXELS = 1600
COLOURS = {
    "area": "#dc143c",
    "cage": "#ff0000",
    "station": "#1f9eff",
    "transit": "#32cd32",
    "sighting": "#ffd700",
    "sphere": "#9400d3",
    "land": "#8b6d3f",
}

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


# ---------------------------------------------------------------- bathymetry overlay


def _depth_norm_max_m(terrain: Terrain) -> float:
    depth = terrain.depth_m[terrain.water]
    return float(np.nanpercentile(depth, 99)) if depth.size else 1.0


def _terrain_rgba(terrain: Terrain, vmax_m: float) -> np.ndarray:
    cmap = colormaps[DEPTH_CMAP]
    norm = np.clip(np.nan_to_num(terrain.depth_m) / max(vmax_m, 1e-9), 0.0, 1.0)
    rgba = (cmap(CMAP_LOW + (1 - CMAP_LOW) * norm) * 255).astype(np.uint8)
    rgba[terrain.land] = LAND_RGBA
    rgba[terrain.unknown] = UNKNOWN_RGBA
    return rgba


def _mercator_grid(terrain: Terrain) -> tuple[Affine, int, int]:
    """A north-up EPSG:3857 grid that contains the whole terrain, at most MAX_OVERLAY_PIXELS a side."""
    rows, cols = terrain.shape
    default, _, _ = calculate_default_transform(terrain.crs, "EPSG:3857", cols, rows, *terrain.bounds)
    left, bottom, right, top = transform_bounds(terrain.crs, "EPSG:3857", *terrain.bounds, densify_pts=51)
    res = max(default.a, (right - left) / MAX_OVERLAY_PIXELS, (top - bottom) / MAX_OVERLAY_PIXELS)
    width, height = math.ceil((right - left) / res), math.ceil((top - bottom) / res)
    return Affine(res, 0.0, left, 0.0, -res, top), height, width


def bathymetry_overlay(terrain: Terrain) -> tuple[str, list[list[float]], float]:
    """The terrain as a Web-Mercator PNG for a Leaflet ImageOverlay.

    Leaflet stretches an image overlay linearly in Web-Mercator pixels, so the
    depth colours are reprojected (nearest neighbour) onto a regular
    EPSG:3857 grid; the overlay is then exact at any zoom.

    Returns
    -------
    url : str
        ``data:image/png;base64,...``
    bounds : [[south, west], [north, east]]
        Latitude/longitude of the image corners.
    vmax_m : float
        Depth of the darkest colour (99th percentile of the water depths).
    """
    vmax_m = _depth_norm_max_m(terrain)
    src = np.moveaxis(_terrain_rgba(terrain, vmax_m), -1, 0)
    transform, height, width = _mercator_grid(terrain)
    dst = np.zeros((4, height, width), dtype=np.uint8)
    for band in range(4):
        reproject(
            src[band],
            dst[band],
            src_transform=terrain.transform,
            src_crs=terrain.crs,
            dst_transform=transform,
            dst_crs="EPSG:3857",
            resampling=Resampling.nearest,
            dst_nodata=0,
        )
    buf = io.BytesIO()
    imsave(buf, np.moveaxis(dst, 0, -1), format="png")
    left, top = transform @ (0, 0)
    right, bottom = transform @ (width, height)
    to_lonlat = Transformer.from_crs("EPSG:3857", "EPSG:4326", always_xy=True)
    west, south = to_lonlat.transform(left, bottom)
    east, north = to_lonlat.transform(right, top)
    url = "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode("ascii")
    return url, [[south, west], [north, east]], vmax_m


def _land_geojson(terrain: Terrain) -> dict[str, Any]:
    """Land cells as lon/lat polygons (cell edges, simplified by half a cell)."""
    polygons = [
        shapely.geometry.shape(geom)
        for geom, _ in rasterio.features.shapes(
            terrain.land.astype(np.uint8), mask=terrain.land, transform=terrain.transform
        )
    ]
    features = []
    for polygon in polygons:
        simple = polygon.simplify(terrain.cell_size_m / 2, preserve_topology=True)
        lonlat = export.lonlat_geometry(simple, terrain.crs)
        features.append({"type": "Feature", "properties": {}, "geometry": shapely.geometry.mapping(lonlat)})
    return {"type": "FeatureCollection", "features": features}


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


class _Legend(MacroElement):
    """A plain HTML legend as a Leaflet control (no d3, unlike branca's colormaps)."""

    _template = Template("""
        {% macro header(this, kwargs) %}
        <style>
          .geocage-legend {background: rgba(255,255,255,0.9); padding: 6px 8px; font: 12px sans-serif;
                           border-radius: 4px; box-shadow: 0 0 4px rgba(0,0,0,0.3); line-height: 1.4;}
          .geocage-legend .bar {width: 180px; height: 10px; margin: 2px 0;}
          .geocage-legend .ticks {display: flex; justify-content: space-between; width: 180px;}
          .geocage-legend .sw {display: inline-block; width: 12px; height: 12px; margin-right: 4px;
                               vertical-align: -2px; border: 1px solid #777;}
        </style>
        {% endmacro %}
        {% macro script(this, kwargs) %}
        var {{ this.get_name() }} = L.control({position: 'bottomleft'});
        {{ this.get_name() }}.onAdd = function () {
            var div = L.DomUtil.create('div', 'geocage-legend');
            div.innerHTML = {{ this.html|tojson }};
            return div;
        };
        {{ this.get_name() }}.addTo({{ this._parent.get_name() }});
        {% endmacro %}
    """)

    def __init__(self, vmax_m: float) -> None:
        super().__init__()
        self._name = "Legend"
        cmap = colormaps[DEPTH_CMAP]
        stops = ", ".join(
            "#{:02x}{:02x}{:02x}".format(*(int(255 * c) for c in cmap(CMAP_LOW + (1 - CMAP_LOW) * f)[:3]))
            for f in np.linspace(0, 1, 7)
        )
        swatch = '<span class="sw" style="background:{}"></span>{}'
        self.html = (
            f"<b>Depth (m)</b><div class='bar' style='background: linear-gradient(to right, {stops})'>"
            f"</div><div class='ticks'><span>0</span><span>{vmax_m / 2:,.0f}</span>"
            f"<span>&ge; {vmax_m:,.0f}</span></div>"
            + swatch.format(f"rgb{LAND_RGBA[:3]}", "land")
            + " &nbsp; "
            + swatch.format("rgba(150,150,150,0.55)", "unknown (no data)")
        )


# ---------------------------------------------------------------- map layers


def _features(fc: dict[str, Any], kind: str) -> list[dict[str, Any]]:
    return [f for f in fc["features"] if f["properties"]["kind"] == kind]


def _hms(seconds: float | None) -> str:
    if seconds is None or not math.isfinite(seconds):
        return "–"
    s = round(seconds)
    return f"{s // 3600:d}:{s % 3600 // 60:02d}:{s % 60:02d}"


def _add_vectors(m: folium.Map, plan: Plan, fc: dict[str, Any]) -> None:
    for f in _features(fc, "contaminated_area"):
        if f["geometry"] is not None:
            tip = f"Contaminated area at {f['properties']['at_time']}"
            folium.GeoJson(
                f,
                name="Contaminated area",
                tooltip=tip,
                style_function=lambda _: {"color": COLOURS["area"], "weight": 2, "fillOpacity": 0.25},
            ).add_to(m)
    for f in _features(fc, "cage"):
        p = f["properties"]
        tip = (
            f"{p['cage_type'].capitalize()} cage: length {p['length_m']:,.0f} m, "
            f"wall area {p['wall_area_m2']:,.0f} m²"
        )
        folium.GeoJson(
            f,
            name="Cage",
            tooltip=tip,
            style_function=lambda _: {"color": COLOURS["cage"], "weight": 4, "opacity": 0.9},
        ).add_to(m)
    transits = folium.FeatureGroup(name="Transits").add_to(m)
    for f in _features(fc, "transit"):
        p = f["properties"]
        line = [(c[1], c[0]) for c in f["geometry"]["coordinates"]]
        folium.PolyLine(
            line,
            color=COLOURS["transit"],
            weight=2,
            dash_array="6 4",
            tooltip=f"AUV {p['auv_id']} transit: {p['length_m']:,.0f} m, ETA {_hms(p['eta_s'])}",
        ).add_to(transits)


def _station_popup(p: dict[str, Any]) -> str:
    eta = "–" if p["eta_s"] is None else f"{_hms(p['eta_s'])} ({p['eta_s']:,.0f} s)"
    return (
        f"<b>AUV {p['auv_id']}</b> ({p['cage_type']})<br>depth {p['depth_m']:.1f} m<br>"
        f"ETA {eta}<br>sensor range {p['sensor_range_m']:,.0f} m"
    )


def _stations_by_position(fc: dict[str, Any]) -> dict[tuple[float, float], list[dict[str, Any]]]:
    """Station properties grouped by (lon, lat): vehicles stacked in depth share one marker."""
    groups: dict[tuple[float, float], list[dict[str, Any]]] = {}
    for f in _features(fc, "station"):
        lon, lat, _ = f["geometry"]["coordinates"]
        groups.setdefault((lon, lat), []).append(f["properties"])
    return groups


_MARKERS = {"sighting": (6, "#7a5c00", 1.0), "station": (7, "#003b6f", 0.95)}  # radius px, edge, opacity


def _marker(group: folium.FeatureGroup, kind: str, lat: float, lon: float, **options: Any) -> None:
    """A filled circle marker in the style of ``kind`` (tooltip, popup, class name in ``options``)."""
    radius, edge, opacity = _MARKERS[kind]
    folium.CircleMarker(
        [lat, lon], radius=radius, color=edge, weight=2, fill=True, fill_color=COLOURS[kind],
        fill_opacity=opacity, **options,
    ).add_to(group)  # fmt: skip


def _add_points(m: folium.Map, plan: Plan, fc: dict[str, Any]) -> None:
    # drawn in this order, so stations (the markers users click) are on top
    if plan.sphere is not None:
        s = plan.sphere
        lon, lat = export.lonlat_geometry(shapely.Point(s.centre_x_m, s.centre_y_m), plan.crs).coords[0]
        group = folium.FeatureGroup(name="Capture sphere").add_to(m)
        folium.Circle(
            [lat, lon],
            radius=s.radius_m,
            color=COLOURS["sphere"],
            weight=2,
            fill=True,
            fill_opacity=0.1,
            tooltip=(f"Capture sphere: radius {s.radius_m:,.1f} m, centre depth {s.centre_depth_m:.1f} m"),
        ).add_to(group)
    sightings = folium.FeatureGroup(name="Sightings").add_to(m)
    for f in _features(fc, "sighting"):
        p = f["properties"]
        lon, lat, _ = f["geometry"]["coordinates"]
        tooltip = f"Sighting {p['index']}: {p['time']}, depth {p['depth_m']:.1f} m"
        _marker(sightings, "sighting", lat, lon, tooltip=tooltip)
    stations = folium.FeatureGroup(name="Stations").add_to(m)
    for (lon, lat), group in _stations_by_position(fc).items():
        ids = [p["auv_id"] for p in group]
        body = "<hr style='margin:4px 0'>".join(_station_popup(p) for p in group)
        _marker(
            stations, "station", lat, lon,
            class_name=" ".join(["geocage-station", *(f"geocage-auv-{k}" for k in ids)]),
            popup=folium.Popup(body, max_width=260), tooltip="AUV " + ", ".join(str(k) for k in ids),
        )  # fmt: skip


def _build_map(plan: Plan, terrain: Terrain, fc: dict[str, Any], title: str) -> tuple[Figure, folium.Map]:
    root = Figure(title=title)
    m = folium.Map(
        tiles=None, control_scale=True, height="75vh", width="100%", zoom_snap=0.25, zoom_delta=0.5
    )
    root.add_child(m)
    url, bounds, vmax_m = bathymetry_overlay(terrain)
    folium.raster_layers.ImageOverlay(
        url, bounds=bounds, name="Bathymetry", opacity=0.9, interactive=False, zindex=1
    ).add_to(m)
    folium.GeoJson(
        _land_geojson(terrain),
        name="Land",
        style_function=lambda _: {
            "color": COLOURS["land"],
            "weight": 1,
            "fillColor": "#decba4",
            "fillOpacity": 1.0,
        },
    ).add_to(m)
    _add_vectors(m, plan, fc)
    _add_points(m, plan, fc)
    MeasureControl(
        position="topleft",
        primary_length_unit="meters",
        secondary_length_unit="kilometers",
        primary_area_unit="sqmeters",
        secondary_area_unit="hectares",
    ).add_to(m)
    folium.LayerControl(collapsed=False).add_to(m)
    _Legend(vmax_m).add_to(m)
    west, south, _, east, north, _ = fc.get(
        "bbox", [bounds[0][1], bounds[0][0], 0, bounds[1][1], bounds[1][0], 0]
    )
    pad_lat, pad_lon = 0.15 * (north - south) + 1e-4, 0.15 * (east - west) + 1e-4
    m.fit_bounds([[south - pad_lat, west - pad_lon], [north + pad_lat, east + pad_lon]])
    return root, m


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
        f"<tr><td>{s.auv_id}</td><td>{s.depth_m:.1f}</td><td>{_hms(s.eta_s)}</td>"
        f"<td>{s.sensor_range_m:,.0f}</td>"
        f"<td>{transit[s.auv_id].length_m:,.0f}</td></tr>"
        if s.auv_id in transit
        else f"<tr><td>{s.auv_id}</td><td>{s.depth_m:.1f}</td><td>{_hms(s.eta_s)}</td>"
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
    fc = export.plan_feature_collection(plan)
    root, m = _build_map(plan, terrain, fc, title)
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
    out = export.write_atomic(path, text)
    logger.info("wrote %s: %.1f MB", out, len(text.encode("utf-8")) / 1e6)
    return out
