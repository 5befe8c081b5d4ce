"""The report's header and tables (private to :mod:`geocage.report.page`), from ``summary.json``.

:func:`header_html` says the decision in words (contain, capture, or
"Cannot close" in red with why and what would make a plan), the AUVs used of
those available, the close time and the margin (with ``margin_warning``
when summary.json has one). :func:`tables_html` gives the vehicles, every
figure of summary.json (nested values as nested tables, never raw JSON;
``cover_gap`` as a percentage), the inputs with their checksums and the
design-time search. summary.json is read defensively: keys other stages add
later (``flyable``, ``advice``, ``terrain_conflicts``, ...) may be missing or
take any JSON shape.
"""

from __future__ import annotations

import html
import math
from collections.abc import Mapping
from datetime import datetime
from typing import Any

from geocage.model import Plan
from geocage.report.map import hms

__all__ = ["cannot_close", "header_html", "tables_html"]


# ---------------------------------------------------------------- header and tables

_SEPARATE = ("inputs", "search")  # keys with their own tables


def _number(value: Any) -> float | None:
    return float(value) if isinstance(value, int | float) and not isinstance(value, bool) else None


def _format_scalar(value: Any, key: str = "") -> str:
    if value is None:
        return "–"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float) and not math.isfinite(value):
        return "–"
    if key == "cover_gap" and _number(value) is not None:
        return f"{100 * float(value):.1f} %"
    if isinstance(value, int):
        return f"{value:,d}"
    if isinstance(value, float):
        return f"{value:,.1f}" if abs(value) >= 10 or value == 0 else f"{value:.3g}"
    return html.escape(str(value))


def _format_value(value: Any, key: str = "") -> str:
    """A summary.json value as HTML: scalars formatted, mappings and lists as nested tables."""
    if isinstance(value, Mapping):
        if not value:
            return "–"
        rows = "".join(
            f"<tr><th><code>{html.escape(str(k))}</code></th><td>{_format_value(v, str(k))}</td></tr>"
            for k, v in value.items()
        )
        return f"<table class='geocage-nested'>{rows}</table>"
    if isinstance(value, list | tuple):
        if not value:
            return "–"
        if all(isinstance(v, Mapping) for v in value):
            cols = list(dict.fromkeys(k for v in value for k in v))
            head = "".join(f"<th><code>{html.escape(str(c))}</code></th>" for c in cols)
            body = "".join(
                "<tr>" + "".join(f"<td>{_format_value(v.get(c), str(c))}</td>" for c in cols) + "</tr>"
                for v in value
            )
            return f"<table class='geocage-nested'><tr>{head}</tr>{body}</table>"
        return ", ".join(_format_value(v, key) for v in value)
    return _format_scalar(value, key)


def _as_text(value: Any) -> str:
    """Advice or a reason, whatever shape another stage gives it, as plain text."""
    if value is None or value is False:
        return ""
    if isinstance(value, str):
        return value
    if isinstance(value, Mapping):
        text = value.get("message") or value.get("text") or value.get("advice")
        if isinstance(text, str):
            return text
        return "; ".join(
            f"{k}: {_as_text(v) if not isinstance(v, int | float) else v}" for k, v in value.items()
        )
    if isinstance(value, list | tuple):
        return "; ".join(_as_text(v) for v in value if _as_text(v))
    return str(value)


def cannot_close(summary: Mapping[str, Any]) -> bool:
    """True if summary.json says the plan cannot close: ``reachable`` or ``flyable`` false."""
    return summary.get("reachable") is False or summary.get("flyable") is False


def _why_not(summary: Mapping[str, Any]) -> str:
    reasons = []
    if summary.get("flyable") is False:
        reasons.append(_as_text(summary.get("flyable_reason")) or "the missions cannot be flown as planned")
    conflicts = summary.get("terrain_conflicts")
    if conflicts:
        n = len(conflicts) if isinstance(conflicts, list | tuple | Mapping) else conflicts
        reasons.append(f"terrain conflicts: {_as_text(n) if not isinstance(n, int) else n}")
    margin = _number(summary.get("containment_margin_s"))
    if summary.get("reachable") is False:
        if margin is not None and margin < 0:
            reasons.append(f"the best cage found closes {-margin:,.0f} s ({hms(-margin)}) too late")
        else:
            reasons.append("no cage found closes before the entity can reach it")
    stop = summary.get("search_stop")
    if isinstance(stop, str) and stop and stop != "found":
        reasons.append(f"search: {stop}")
    return "; ".join(reasons)


def _decision_words(summary: Mapping[str, Any]) -> tuple[str, str]:
    """(headline, class) of the plan's decision."""
    if cannot_close(summary):
        return "Cannot close", "geocage-red"
    decision = summary.get("decision")
    if decision == "capture" or (decision is None and summary.get("cage_type") == "capturing"):
        return "Capture: a capturing cage closes around the entity at the later sighting", "geocage-ok"
    if decision == "contain" or summary.get("cage_type") == "containing":
        return "Contain: the containing wall closes before the entity can reach it", "geocage-ok"
    return html.escape(str(decision or summary.get("cage_type") or "plan")), "geocage-ok"


def _close_text(plan: Plan) -> str:
    summary = plan.summary
    close = summary.get("close_time")
    if not isinstance(close, str):
        return "–"
    try:
        after = (
            datetime.fromisoformat(close.replace("Z", "+00:00")) - plan.sightings[0].time
        ).total_seconds()
    except (ValueError, IndexError, TypeError):
        return html.escape(close)
    return f"{html.escape(close)} ({hms(after)} after the first sighting)"


def _margin_text(summary: Mapping[str, Any]) -> str:
    margin = _number(summary.get("containment_margin_s"))
    text = "–" if margin is None else f"{margin:,.0f} s ({'-' if margin < 0 else ''}{hms(abs(margin))})"
    warning = summary.get("margin_warning")
    if warning:
        words = _as_text(warning) if not isinstance(warning, bool) else ""
        words = words or "the margin is under 60 s or 5 % of the close time: little room for delays"
        text += f" <span class='geocage-warning'>⚠ {html.escape(words)}</span>"
    return text


def header_html(plan: Plan) -> str:
    """The decision in words (red when the plan cannot close: why, and what would), then the key figures."""
    summary = plan.summary
    headline, cls = _decision_words(summary)
    parts = [f"<div class='geocage-decision {cls}'><div class='geocage-headline'>{headline}</div>"]
    if cannot_close(summary):
        why = _why_not(summary)
        would = _as_text(summary.get("advice"))
        if why:
            parts.append(f"<div class='geocage-why'><b>Why:</b> {html.escape(why)}</div>")
        if would:
            parts.append(f"<div class='geocage-would'><b>What would:</b> {html.escape(would)}</div>")
    parts.append("</div>")
    used, available = summary.get("auv_count", len(plan.stations)), summary.get("auvs_available")
    figures = [
        ("AUVs used", f"{_format_scalar(used)} of {_format_scalar(available)} available"),
        (
            "Cage",
            f"{html.escape(plan.cage_type)}, wall {plan.wall_area_m2:,.0f} m², "
            f"line {plan.cage_length_m:,.0f} m",
        ),
        ("Close time", _close_text(plan)),
        ("Margin", _margin_text(summary)),
    ]
    capture = summary.get("capture")
    if isinstance(capture, Mapping):
        radius, after = _number(capture.get("radius_m")), _number(capture.get("close_after_sighting_s"))
        text = f"radius {radius:,.1f} m" if radius is not None else "radius –"
        if after is not None:
            text += f", closes {after:,.0f} s ({hms(after)}) after its sighting"
        if _number(capture.get("margin_m")) is not None:
            text += f", margin {capture['margin_m']:,.1f} m"
        if capture.get("reachable") is False:
            text += " — does not close in time, so the plan is the containing cage"
        figures.append(("Capture", text))
    rows = "".join(f"<tr><th>{k}</th><td>{v}</td></tr>" for k, v in figures)
    return "".join(parts) + f"<table class='geocage-keyfigures'>{rows}</table>"


def _inputs_html(summary: Mapping[str, Any]) -> str:
    inputs = summary.get("inputs")
    if not isinstance(inputs, Mapping) or not inputs:
        return ""
    rows = []
    for name, entry in inputs.items():
        if not isinstance(entry, Mapping):
            rows.append(
                f"<tr><td>{html.escape(str(name))}</td><td colspan='3'>{_format_value(entry)}</td></tr>"
            )
            continue
        where = entry.get("path") or entry.get("name") or "–"
        sha = entry.get("sha256")
        extra = {k: v for k, v in entry.items() if k not in ("path", "name", "sha256")}
        rows.append(
            f"<tr><td>{html.escape(str(name))}</td><td><code>{html.escape(str(where))}</code></td>"
            f"<td><code class='geocage-sha'>{html.escape(str(sha)) if sha else '–'}</code></td>"
            f"<td>{_format_value(extra) if extra else ''}</td></tr>"
        )
    return (
        "<table class='geocage-inputs'><caption>Inputs (verify re-reads these and checks the sha256)"
        "</caption>"
        "<tr><th>input</th><th>file</th><th>sha256</th><th>more</th></tr>" + "".join(rows) + "</table>"
    )


def _search_html(summary: Mapping[str, Any]) -> str:
    trace = [e for e in summary.get("search") or [] if isinstance(e, Mapping)]
    if not trace:
        return ""
    chosen = _number(summary.get("design_time_s"))
    known = ("design_s", "feasible", "stations", "wall_area_m2", "close_s", "margin_s", "note")
    rows = []
    for e in trace:
        design = _number(e.get("design_s"))
        mark = chosen is not None and design is not None and math.isclose(design, chosen, rel_tol=1e-9)
        other = {k: v for k, v in e.items() if k not in known}
        note = " ".join(
            filter(None, [html.escape(_as_text(e.get("note"))), _format_value(other) if other else ""])
        )
        rows.append(
            f"<tr class='{'geocage-chosen' if mark else ''}'>"
            f"<td>{_format_scalar(design)}{' ◀ chosen' if mark else ''}</td><td>{hms(design)}</td>"
            f"<td>{_format_scalar(bool(e.get('feasible')))}</td><td>{_format_scalar(e.get('stations'))}</td>"
            f"<td>{_format_scalar(e.get('wall_area_m2'))}</td><td>{_format_scalar(e.get('close_s'))}</td>"
            f"<td>{_format_scalar(e.get('margin_s'))}</td><td class='geocage-note'>{note}</td></tr>"
        )
    stop = summary.get("search_stop")
    caption = "Design-time search" + (f" (stopped: {html.escape(str(stop))})" if stop else "")
    return (
        f"<table class='geocage-search'><caption>{caption}</caption><tr><th>design time (s)</th>"
        "<th>h:mm:ss</th><th>closes in time</th><th>stations</th><th>wall area (m²)</th>"
        "<th>closes at (s)</th><th>margin (s)</th><th>note</th></tr>" + "".join(rows) + "</table>"
    )


def _vehicles_html(plan: Plan) -> str:
    multi = len(plan.phases) > 1
    rows = []
    for i, phase in enumerate(plan.phases):
        transit = {t.auv_id: t for t in phase.transits}
        for s in sorted(phase.stations, key=lambda s: s.auv_id):
            length = f"{transit[s.auv_id].length_m:,.0f}" if s.auv_id in transit else "–"
            cell = f"<td>{i + 1} ({html.escape(phase.cage_type)})</td>" if multi else ""
            rows.append(
                f"<tr><td>{s.auv_id}</td>{cell}<td>{s.depth_m:.1f}</td><td>{hms(s.eta_s)}</td>"
                f"<td>{s.sensor_range_m:,.0f}</td><td>{length}</td></tr>"
            )
    head = (
        "<tr><th>AUV</th>" + ("<th>phase</th>" if multi else "") + "<th>depth (m)</th>"
        "<th>ETA (h:mm:ss)</th><th>sensor range (m)</th><th>transit (m)</th></tr>"
    )
    if cannot_close(plan.summary):
        return (
            "<details class='geocage-vehicles geocage-not-a-mission'><summary>Stations of the best cage "
            "found — it cannot close in time: not a mission to fly</summary><table>"
            + head + "".join(rows) + "</table></details>"
        )  # fmt: skip
    return "<table class='geocage-vehicles'><caption>Vehicles</caption>" + head + "".join(rows) + "</table>"


def tables_html(plan: Plan) -> str:
    summary = plan.summary
    rows = "".join(
        f"<tr><th><code>{html.escape(str(k))}</code></th><td>{_format_value(v, str(k))}</td></tr>"
        for k, v in summary.items()
        if k not in _SEPARATE
    )
    return (
        "<div class='geocage-tables'>" + _vehicles_html(plan)
        + "<table class='geocage-summary'><caption>All figures (summary.json; see docs/summary.schema.json)"
        "</caption>" + rows + "</table></div>"
        + "<div class='geocage-tables'>" + _inputs_html(summary) + "</div>"
        + "<div class='geocage-tables'>" + _search_html(summary) + "</div>"
    )  # fmt: skip
