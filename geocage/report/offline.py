"""What makes a folium page work offline: vendored assets inlined, static HTML, inline figures.

Shared by the plan report (:mod:`geocage.report.page`) and the sweep report
(:mod:`geocage.sweep.report`). Every script and style sheet folium would
fetch from a CDN (Leaflet, jQuery, leaflet-measure) is inlined from
``geocage/vendor/`` (see its README for versions and licences); Bootstrap,
Font Awesome and awesome-markers are dropped, since the reports draw only
circle markers, lines and polygons.
"""

from __future__ import annotations

import base64
import io
import json
import re
from importlib import resources
from typing import Any

from branca.element import Element, Figure, MacroElement
from folium.template import Template
from matplotlib.figure import Figure as MplFigure

__all__ = ["StaticHtml", "inline_assets", "png_data_uri", "walk_elements"]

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


def walk_elements(element: Any):
    """The element and all its descendants, parents first."""
    yield element
    for child in list(getattr(element, "_children", {}).values()):
        yield from walk_elements(child)


def inline_assets(root: Figure) -> None:
    """Replace folium's CDN links by inline copies of the vendored files."""
    needed: set[str] = set()
    for element in walk_elements(root):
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


class StaticHtml(MacroElement):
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


def png_data_uri(figure: MplFigure | bytes) -> str:
    """A matplotlib figure (or PNG bytes) as a data URI for an inline <img>."""
    if isinstance(figure, bytes):
        raw = figure
    else:
        buf = io.BytesIO()
        figure.savefig(buf, format="png", dpi=110)
        raw = buf.getvalue()
    return "data:image/png;base64," + base64.b64encode(raw).decode("ascii")
