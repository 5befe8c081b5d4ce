"""The folium map of the report (private to :mod:`geocage.report.page`): terrain, plan layers, controls.

:func:`build_map` draws a plan on the terrain it was made on: the bathymetry
as a Web-Mercator PNG overlay (:func:`bathymetry_overlay`) with its legend,
the land polygons, the contaminated area, the cage, the transits, the
sightings, the stations and any capture sphere, a measure tool and the layer
control. The colours (:data:`COLOURS`, :data:`LAND_RGBA`, ...) live here
because the map draws with them; :mod:`geocage.report.page` re-exports them and
:func:`bathymetry_overlay`. The map is apart from :mod:`geocage.report.page` so
that the report module holds the page around it: the tables and figures
below the map, the inlined offline assets and the check that the rendered
HTML loads nothing from the network. Imports go one way: nothing here comes
from :mod:`geocage.report.page`.
"""

from __future__ import annotations

import base64
import html
import io
import math
from typing import Any

import folium
import numpy as np
import rasterio.features
import shapely
from affine import Affine
from branca.element import Figure, MacroElement
from folium.plugins import MeasureControl
from folium.template import Template
from matplotlib import colormaps
from matplotlib.image import imsave
from pyproj import Transformer
from rasterio.warp import Resampling, calculate_default_transform, reproject, transform_bounds

from geocage.export import lonlat_geometry
from geocage.model import Plan
from geocage.terrain.read import Terrain

__all__ = [
    "CMAP_LOW",
    "COLOURS",
    "DEPTH_CMAP",
    "LAND_RGBA",
    "MAX_OVERLAY_PIXELS",
    "PHASE_COLOURS",
    "UNKNOWN_RGBA",
    "bathymetry_overlay",
    "build_map",
    "hms",
    "phase_colours",
    "phase_label",
    "vehicle_starts",
]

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
    "start": "#ffffff",
}
# per phase (containing, then capturing, ...): cage, contaminated area, transits
PHASE_COLOURS = (
    {"cage": "#e8000b", "area": "#ff6f61", "transit": "#1a9e1a"},
    {"cage": "#7b2cbf", "area": "#c77dff", "transit": "#ff8c00"},
    {"cage": "#b35806", "area": "#fdb863", "transit": "#0077b6"},
)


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
        lonlat = lonlat_geometry(simple, terrain.crs)
        features.append({"type": "Feature", "properties": {}, "geometry": shapely.geometry.mapping(lonlat)})
    return {"type": "FeatureCollection", "features": features}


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
          .geocage-legend .ln {display: inline-block; width: 22px; height: 0; margin-right: 4px;
                               vertical-align: 3px;}
          .geocage-legend .dot {display: inline-block; width: 10px; height: 10px; margin-right: 4px;
                                border-radius: 50%; border: 2px solid; vertical-align: -2px;}
          .geocage-legend .head {font-weight: 600; margin-top: 4px;}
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

    def __init__(self, vmax_m: float, plan: Plan | None = None) -> None:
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
            + ("" if plan is None else legend_layers_html(plan))
        )


def legend_layers_html(plan: Plan) -> str:
    """Legend rows for every plan layer: per phase its cage, area and transits, then the markers."""
    line = '<div class="row"><span class="ln" style="border-top:{w}px {s} {c}"></span>{t}</div>'
    area = '<div class="row"><span class="sw" style="background:{f};border-color:{c}"></span>{t}</div>'
    dot = '<div class="row"><span class="dot" style="background:{f};border-color:{c}"></span>{t}</div>'
    rows = []
    for i, phase in enumerate(plan.phases):
        c = phase_colours(i)
        head = f"Phase {i + 1}: {phase.cage_type}" if len(plan.phases) > 1 else "Plan"
        rows.append(f"<div class='head geocage-legend-phase'>{head}</div>")
        rows.append(line.format(w=5, s="solid", c=c["cage"], t=f"{phase.cage_type} cage"))
        rows.append(area.format(f=c["area"] + "55", c=c["area"], t="contaminated area"))
        rows.append(line.format(w=3, s="dashed", c=c["transit"], t="transit"))
    rows.append(dot.format(f=COLOURS["station"], c=_MARKERS["station"][1], t="station (sensor disc centre)"))
    rows.append(dot.format(f=COLOURS["start"], c=_MARKERS["start"][1], t="vehicle start"))
    rows.append(dot.format(f=COLOURS["sighting"], c=_MARKERS["sighting"][1], t="sighting"))
    if any(p.sphere is not None for p in plan.phases):
        rows.append(area.format(f=COLOURS["sphere"] + "33", c=COLOURS["sphere"], t="capture sphere"))
    return "<div class='geocage-legend-layers'>" + "".join(rows) + "</div>"


# ---------------------------------------------------------------- map layers


def _features(fc: dict[str, Any], kind: str) -> list[dict[str, Any]]:
    return [f for f in fc["features"] if f["properties"]["kind"] == kind]


def hms(seconds: float | None) -> str:
    """Seconds as h:mm:ss for tooltips and tables ("–" for None, inf or NaN)."""
    if seconds is None or not math.isfinite(seconds):
        return "–"
    s = round(seconds)
    return f"{s // 3600:d}:{s % 3600 // 60:02d}:{s % 60:02d}"


def phase_colours(index: int) -> dict[str, str]:
    """The colours of phase ``index`` (0-based): its cage, contaminated area and transits."""
    return PHASE_COLOURS[index % len(PHASE_COLOURS)]


def phase_label(plan: Plan, index: int) -> str:
    """ "" for a one-phase plan, else " — phase K (containing)" to suffix a layer name."""
    if len(plan.phases) == 1:
        return ""
    return f" — phase {index + 1} ({plan.phases[index].cage_type})"


def _add_vectors(m: folium.Map, plan: Plan) -> None:
    """Per phase: its contaminated area, its cage and its transits, each in the phase's colours.

    The cage is drawn three times: a wide translucent band, a white casing and
    the line itself, so that a wall only a few cells long (across a strait
    between islands) is still a visible mark when the map shows the whole
    survey, and the line stands out on any background when zoomed in.
    """
    transits = folium.FeatureGroup(name="Transits").add_to(m)
    for i, phase in enumerate(plan.phases):
        colours, suffix = phase_colours(i), phase_label(plan, i)
        area = phase.contaminated_area
        if area is not None and not area.is_empty:
            at = phase.contaminated_at_time.isoformat().replace("+00:00", "Z")
            folium.GeoJson(
                shapely.geometry.mapping(lonlat_geometry(area, plan.crs)),
                name="Contaminated area" + suffix,
                tooltip=f"Contaminated area{suffix} at {at}",
                style_function=lambda _, c=colours["area"]: {
                    "color": c, "weight": 2, "fillColor": c, "fillOpacity": 0.22,
                },
            ).add_to(m)  # fmt: skip
        lines = phase.cage_lines
        if lines is not None and not lines.is_empty:
            tip = (
                f"{phase.cage_type.capitalize()} cage{suffix}: length {phase.cage_length_m:,.0f} m, "
                f"wall area {phase.wall_area_m2:,.0f} m²"
            )
            geometry = shapely.geometry.mapping(lonlat_geometry(lines, plan.crs))
            group = folium.FeatureGroup(name="Cage" + suffix).add_to(m)
            for style in (  # a wide translucent band: a wall a few cells long still shows at any zoom
                lambda _, c=colours["cage"]: {"color": c, "weight": 18, "opacity": 0.35, "lineCap": "round"},
                lambda _: {"color": "#ffffff", "weight": 9, "opacity": 0.9, "lineCap": "round"},
            ):
                folium.GeoJson(geometry, style_function=style, interactive=False).add_to(group)
            folium.GeoJson(
                geometry,
                tooltip=tip,
                style_function=lambda _, c=colours["cage"]: {
                    "color": c, "weight": 5, "opacity": 1.0, "lineCap": "round",
                },
            ).add_to(group)  # fmt: skip
        for t in sorted(phase.transits, key=lambda t: t.auv_id):
            path = np.asarray(t.path_xyz_m, dtype=float)
            if len(path) < 2:
                continue
            lonlat = lonlat_geometry(shapely.LineString(path[:, :2]), plan.crs)
            folium.PolyLine(
                [(lat, lon) for lon, lat in lonlat.coords],
                color=colours["transit"],
                weight=2.5,
                dash_array="6 4",
                tooltip=f"AUV {t.auv_id} transit{suffix}: {t.length_m:,.0f} m, ETA {hms(t.eta_s)}",
            ).add_to(transits)


def vehicle_starts(plan: Plan) -> dict[int, tuple[float, float, float]]:
    """Where each assigned vehicle starts (x_m, y_m, depth_m): the first point of its first transit."""
    starts: dict[int, tuple[float, float, float]] = {}
    for phase in plan.phases:
        for t in phase.transits:
            path = np.asarray(t.path_xyz_m, dtype=float)
            if t.auv_id not in starts and len(path):
                starts[t.auv_id] = tuple(float(v) for v in path[0])
    return starts


def _station_popup(p: dict[str, Any]) -> str:
    eta = "–" if p["eta_s"] is None else f"{hms(p['eta_s'])} ({p['eta_s']:,.0f} s)"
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


_MARKERS = {
    "sighting": (6, "#7a5c00", 1.0),
    "station": (7, "#003b6f", 0.95),
    "start": (5, "#000000", 1.0),
}  # radius px, edge, opacity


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
        lon, lat = lonlat_geometry(shapely.Point(s.centre_x_m, s.centre_y_m), plan.crs).coords[0]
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
    starts = folium.FeatureGroup(name="Vehicle starts").add_to(m)
    for auv_id, (x, y, depth) in sorted(vehicle_starts(plan).items()):
        lon, lat = lonlat_geometry(shapely.Point(x, y), plan.crs).coords[0]
        tooltip = f"AUV {auv_id} start, depth {depth:.1f} m"
        _marker(
            starts, "start", lat, lon, tooltip=tooltip, class_name=f"geocage-start geocage-start-{auv_id}"
        )
    stations = folium.FeatureGroup(name="Stations").add_to(m)
    for (lon, lat), group in _stations_by_position(fc).items():
        ids = [p["auv_id"] for p in group]
        body = "<hr style='margin:4px 0'>".join(_station_popup(p) for p in group)
        _marker(
            stations, "station", lat, lon,
            class_name=" ".join(["geocage-station", *(f"geocage-auv-{k}" for k in ids)]),
            popup=folium.Popup(body, max_width=260), tooltip="AUV " + ", ".join(str(k) for k in ids),
        )  # fmt: skip


def build_map(plan: Plan, terrain: Terrain, fc: dict[str, Any], title: str) -> tuple[Figure, folium.Map]:
    """The page Figure titled ``title`` and its map of ``plan`` (``fc``: its lon/lat features)."""
    root = Figure(title=html.escape(title))  # branca puts the title into <title> unescaped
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
    _add_vectors(m, plan)
    _add_points(m, plan, fc)
    MeasureControl(
        position="topleft",
        primary_length_unit="meters",
        secondary_length_unit="kilometers",
        primary_area_unit="sqmeters",
        secondary_area_unit="hectares",
    ).add_to(m)
    folium.LayerControl(collapsed=False).add_to(m)
    _Legend(vmax_m, plan).add_to(m)
    west, south, _, east, north, _ = fc.get(
        "bbox", [bounds[0][1], bounds[0][0], 0, bounds[1][1], bounds[1][0], 0]
    )
    pad_lat, pad_lon = 0.15 * (north - south) + 1e-4, 0.15 * (east - west) + 1e-4
    m.fit_bounds([[south - pad_lat, west - pad_lon], [north + pad_lat, east + pad_lon]])
    return root, m
