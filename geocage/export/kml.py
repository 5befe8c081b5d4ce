"""Write ``plan.kml``: the layers of ``plan.geojson`` as KML 2.2 for Google Earth.

One Folder per kind of feature of :func:`geocage.export.geojson.plan_feature_collection`
(Sightings, Contaminated area, Cage, Stations, Transits), a shared Style per
kind, the feature properties as ExtendedData; built with fastkml. Written
atomically by :func:`geocage.export.geojson.write_atomic`, as part of the set of
:func:`geocage.export.geojson.write_plan_files`.

References: OGC KML 2.2.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

from fastkml.containers import Document, Folder
from fastkml.data import Data, ExtendedData
from fastkml.enums import AltitudeMode
from fastkml.features import Placemark
from fastkml.geometry import create_kml_geometry
from fastkml.kml import KML
from fastkml.styles import IconStyle, LineStyle, PolyStyle, Style, StyleUrl
from shapely.geometry import shape

from geocage.export.common import write_atomic
from geocage.export.geojson import plan_feature_collection
from geocage.model import Plan

__all__ = ["write_kml"]

logger = logging.getLogger(__name__)

_KML_LAYERS = (  # kind, folder name, line colour aabbggrr, fill colour, width
    ("sighting", "Sightings", "ff00d7ff", "ff00d7ff", 1.0),
    ("contaminated_area", "Contaminated area", "ff3c14dc", "553c14dc", 2.0),
    ("cage", "Cage", "ff0000ff", "00000000", 4.0),
    ("station", "Stations", "ffff9e1f", "ffff9e1f", 1.0),
    ("transit", "Transits", "ff32cd32", "00000000", 2.0),
)


def _kml_name(props: dict[str, Any]) -> str:
    kind = props["kind"]
    if kind == "sighting":
        return f"Sighting {props['index']} at {props['time']}"
    if kind in ("station", "transit"):
        return f"AUV {props['auv_id']} {kind}"
    if kind == "cage":
        return f"{props['cage_type'].capitalize()} cage"
    return "Contaminated area"


def _kml_placemark(feature: dict[str, Any]) -> Placemark:
    props = feature["properties"]
    kind = props["kind"]
    elements = [Data(name=k, value=str(v)) for k, v in props.items() if v is not None]
    kml_geometry = None
    if feature["geometry"] is not None:
        geom = shape(feature["geometry"])
        if kind in ("station", "sighting"):
            kml_geometry = create_kml_geometry(geom, altitude_mode=AltitudeMode.absolute)
        else:
            kml_geometry = create_kml_geometry(
                geom, tessellate=True, altitude_mode=AltitudeMode.clamp_to_ground
            )
    return Placemark(
        name=_kml_name(props),
        description=", ".join(f"{k} = {v}" for k, v in props.items() if k != "kind"),
        style_url=StyleUrl(url=f"#{kind}"),
        extended_data=ExtendedData(elements=elements),
        kml_geometry=kml_geometry,
    )


def _kml_style(kind: str, line: str, fill: str, width: float) -> Style:
    icon = IconStyle(
        color=fill, scale=0.8, icon_href="http://maps.google.com/mapfiles/kml/shapes/shaded_dot.png"
    )
    return Style(
        id=kind,
        styles=[
            icon,
            LineStyle(color=line, width=width),
            PolyStyle(color=fill, fill=fill != "00000000", outline=True),
        ],
    )


def write_kml(plan: Plan, path: Path | str) -> Path:
    """Write ``plan.kml``: the GeoJSON layers as KML 2.2 folders for Google Earth.

    One Folder per kind (Sightings, Contaminated area, Cage, Stations,
    Transits) with a shared Style per kind and the feature properties as
    ExtendedData. Stations and sightings are Points with ``altitudeMode``
    absolute and altitude ``-depth_m``; lines and polygons are clamped to the
    ground and tessellated (transits keep their depths as altitudes).

    Returns
    -------
    Path
        The written file.
    """
    fc = plan_feature_collection(plan)
    folders = []
    for kind, title, *_ in _KML_LAYERS:
        members = [f for f in fc["features"] if f["properties"]["kind"] == kind]
        folders.append(Folder(name=title, features=[_kml_placemark(f) for f in members]))
    doc = Document(
        name=f"geocage {plan.cage_type} plan",
        description=f"geocage plan in {plan.crs.to_string()} exported to EPSG:4326",
        styles=[_kml_style(kind, line, fill, width) for kind, _, line, fill, width in _KML_LAYERS],
        features=folders,
    )
    text = KML(features=[doc]).to_string(prettyprint=True, precision=7)
    out = write_atomic(path, '<?xml version="1.0" encoding="UTF-8"?>\n' + text + "\n")
    logger.debug("wrote %s: %d placemarks", out, len(fc["features"]))
    return out
