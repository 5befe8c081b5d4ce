"""The report's figures (private to :mod:`geocage.report.page`): seabed profile, search, timeline.

:func:`depth_profile_figure` draws the seabed along the containing wall with
every station and its sensor disc, the station labels set in rows above the
seabed so that none overlaps another; :func:`search_figure` draws the
design-time search of ``summary.json`` (stations and wall area against the
design time, reachable or not, the chosen one marked), the search that
decides the plan; :func:`timeline_figure` puts each vehicle's arrival at its
station beside the entity's earliest arrival there, which is what "the cage
closes in time" means station by station.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping
from typing import Any

import numpy as np
import shapely
from matplotlib.figure import Figure as MplFigure
from matplotlib.patches import Ellipse

from geocage.model import Plan
from geocage.reach import entity_arrival_s
from geocage.report.map import COLOURS, phase_colours
from geocage.terrain.read import Terrain

__all__ = ["depth_profile_figure", "label_rows", "search_figure", "timeline_figure", "wall_phase"]


def wall_phase(plan: Plan) -> Plan:
    """The containing phase of ``plan`` (the wall), or ``plan`` itself if it has none."""
    return next((p for p in plan.phases if p.cage_type == "containing"), plan)


def _profile_parts(plan: Plan) -> list[shapely.LineString]:
    lines = plan.cage_lines
    parts = list(lines.geoms) if hasattr(lines, "geoms") else [lines]
    return [p for p in parts if not p.is_empty and p.length > 0]


def label_rows(positions: list[float], min_gap: float) -> list[int]:
    """A row for each label at ``positions`` so that labels in one row are at least ``min_gap`` apart.

    Greedy in the order of position: each label takes the first row whose
    last label is far enough to its left, or opens a new row. Returned in the
    input order; the number of rows is ``max(rows) + 1``.
    """
    order = sorted(range(len(positions)), key=lambda i: positions[i])
    last: list[float] = []
    out = [0] * len(positions)
    for i in order:
        x = positions[i]
        row = next((r for r, end in enumerate(last) if x - end >= min_gap), None)
        if row is None:
            row = len(last)
            last.append(x)
        out[i], last[row] = row, x
    return out


_PROFILE_AXES_IN = (9.5, 2.6)  # width and water height of the profile axes, inches
_LABEL_ROW_PT = 11.0  # height of one row of station labels
_LABEL_WIDTH_PT = 34.0  # room for "AUV 123" at 7.5 pt, with a gap


def depth_profile_figure(plan: Plan, terrain: Terrain, *, spacing_m: float | None = None) -> MplFigure:
    """The seabed along the cage wall with each station's sensor disc.

    The cage lines are sampled every ``spacing_m`` (default half a cell) and
    the depth is :meth:`Terrain.depth_at`. Parts of a MultiLineString are laid
    end to end, separated by dotted lines (where the wall rests on land).
    A station is drawn at its depth and distance along the part nearest to
    it, with its sensor disc (radius ``sensor_range_m``, to scale) when it
    lies within that range of the line. Labels ("AUV k") stand in rows above
    the water (:func:`label_rows`), each tied to its station by a thin line,
    so that they never overlap however close the stations are.
    """
    spacing = spacing_m or terrain.cell_size_m / 2
    plan = wall_phase(plan)
    parts, offsets, offset, curves = _profile_parts(plan), [], 0.0, []
    deepest = max([s.depth_m for s in plan.stations], default=1.0)
    for part in parts:
        d = np.linspace(0.0, part.length, max(2, math.ceil(part.length / spacing) + 1))
        pts = shapely.line_interpolate_point(part, d)
        depth = terrain.depth_at(shapely.get_x(pts), shapely.get_y(pts))
        deepest = max(deepest, float(np.nanmax(depth)) if np.isfinite(depth).any() else 0.0)
        curves.append((part, d, depth, offset))
        offsets.append(offset)
        offset += part.length
    placed = []
    for s in sorted(plan.stations, key=lambda s: s.auv_id):
        point = shapely.Point(s.x_m, s.y_m)
        distances = [part.distance(point) for part in parts]
        if not distances or min(distances) > s.sensor_range_m:
            continue
        k = int(np.argmin(distances))
        placed.append((s, offsets[k] + parts[k].project(point)))
    width = max(offset, 1.0)
    axes_width_pt = 72 * _PROFILE_AXES_IN[0] * 0.86
    rows = label_rows([a for _, a in placed], min_gap=width * _LABEL_WIDTH_PT / axes_width_pt)
    used = max(rows, default=-1) + 1
    fig = MplFigure(
        figsize=(_PROFILE_AXES_IN[0], _PROFILE_AXES_IN[1] + 1.2 + used * _LABEL_ROW_PT / 72),
        layout="constrained",
    )
    ax = fig.add_subplot()
    for _part, d, depth, start in curves:
        ax.plot(start + d, depth, color="#6b4f2a", lw=1.5, label="seabed" if start == 0 else None)
        ax.fill_between(start + d, depth, 1e6, color="#decba4", alpha=0.8, lw=0)
        if start:
            ax.axvline(start, color="0.4", ls=":", lw=1)
    for n, (s, along) in enumerate(placed):
        disc = Ellipse(
            (along, s.depth_m), 2 * s.sensor_range_m, 2 * s.sensor_range_m,
            facecolor=(0.12, 0.62, 1.0, 0.10), edgecolor=(0.0, 0.23, 0.44, 0.7), lw=0.8,
            label="sensor disc (to scale)" if n == 0 else None,
        )  # fmt: skip
        ax.add_patch(disc)
        ax.plot(
            along,
            s.depth_m,
            "o",
            color=COLOURS["station"],
            mec="#003b6f",
            label="station" if n == 0 else None,
        )
    top = deepest * 1.1 + 1.0
    label_band = top * _LABEL_ROW_PT / (72 * _PROFILE_AXES_IN[1])  # one row of labels, in depth metres
    for (s, along), row in zip(placed, rows, strict=True):
        y = -label_band * (row + 0.6)  # row 0 just above the surface, the others above it
        ax.annotate(
            f"AUV {s.auv_id}", (along, s.depth_m), xytext=(along, y), textcoords="data",
            ha="center", va="center", fontsize=7.5, gid=f"auv-label-{s.auv_id}",
            arrowprops={"arrowstyle": "-", "lw": 0.4, "color": "0.55", "shrinkA": 0, "shrinkB": 3},
        )  # fmt: skip
    ax.axhline(0.0, color="#1f77b4", lw=0.8)
    ax.set_xlim(0, width)
    ax.set_ylim(top, -label_band * used if used else 0.0)
    ax.set_yticks([t for t in ax.get_yticks() if 0 <= t <= top])  # no negative depths above the labels
    ax.set_ylim(top, -label_band * used if used else 0.0)
    ax.set_xlabel("distance along the cage (m)")
    ax.set_ylabel("depth (m)")
    ax.set_title(f"Seabed along the {plan.cage_type} cage, stations and sensor discs", fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right", fontsize=8, framealpha=0.9)
    return fig


def _number(value: Any) -> float | None:
    return float(value) if isinstance(value, int | float) and not isinstance(value, bool) else None


def search_figure(summary: Mapping[str, Any]) -> MplFigure | None:
    """Stations and wall area of every design time the search tried; None without a search.

    Filled markers: the cage closes in time (``feasible``); hollow: it does
    not; a cross on the axis: no cage at that design time (its note says
    why). The chosen design time (``design_time_s``) is marked by a line.
    """
    trace = [e for e in summary.get("search") or [] if isinstance(e, Mapping) and _number(e.get("design_s"))]
    if not trace:
        return None
    fig = MplFigure(figsize=(9.5, 3.9), layout="constrained")
    ax = fig.add_subplot()
    area_ax = ax.twinx()
    for feasible, filled in ((True, True), (False, False)):
        pts = [e for e in trace if bool(e.get("feasible")) is feasible]
        xs = [float(e["design_s"]) for e in pts if _number(e.get("stations")) is not None]
        ys = [float(e["stations"]) for e in pts if _number(e.get("stations")) is not None]
        word = "closes in time" if feasible else "too late"
        ax.plot(
            xs,
            ys,
            "o",
            ms=7,
            color="#1f77b4",
            mfc="#1f77b4" if filled else "none",
            label=f"stations ({word})",
        )
        xs = [float(e["design_s"]) for e in pts if _number(e.get("wall_area_m2")) is not None]
        ys = [float(e["wall_area_m2"]) / 1e6 for e in pts if _number(e.get("wall_area_m2")) is not None]
        area_ax.plot(
            xs, ys, "s", ms=6, color="#d62728", mfc="#d62728" if filled else "none", label=f"wall ({word})"
        )
    none = [float(e["design_s"]) for e in trace if _number(e.get("stations")) is None]
    if none:
        ax.plot(none, [0] * len(none), "x", color="0.3", ms=7, clip_on=False, label="no stations (see note)")
    chosen = _number(summary.get("design_time_s"))
    if chosen is not None:
        ax.axvline(chosen, color="#2ca02c", lw=2, alpha=0.7, label=f"chosen: {chosen:,.0f} s")
    ax.set_xscale("log")
    for axis in (ax, area_ax):
        axis.set_ylim(0, axis.get_ylim()[1] * 1.12 + 1e-9)
    ax.set_xlabel("design time after the sighting (s, log scale)")
    ax.set_ylabel("stations (AUVs)", color="#1f77b4")
    area_ax.set_ylabel("wall area (km²)", color="#d62728")
    ax.set_title("Design-time search: each cage tried", fontsize=10)
    ax.grid(alpha=0.3)
    handles = [h for a in (ax, area_ax) for h in a.get_legend_handles_labels()[0]]
    ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.2), fontsize=7.5, ncol=4)
    return fig


def _deploy_offset_s(plan: Plan, phase: Plan) -> float | None:
    """Seconds from the phase's sighting to the vehicles leaving, from summary.json's close time."""
    summary = plan.summary
    figures = summary if phase is plan else summary.get("containing") or {}
    close, bottleneck = figures.get("close_time"), _number(figures.get("bottleneck_eta_s"))
    if not isinstance(close, str) or bottleneck is None or not phase.sightings:
        return None
    from datetime import datetime

    try:
        closed = datetime.fromisoformat(close.replace("Z", "+00:00"))
    except ValueError:
        return None
    return (closed - phase.sightings[0].time).total_seconds() - bottleneck


def _quiet_arrival_s(terrain: Terrain, xy_m: tuple[float, float], speed_m_s: float) -> np.ndarray:
    """The entity's arrival field, without logging the reach stage's line a second time."""
    reach_logger = logging.getLogger(entity_arrival_s.__module__)
    was = reach_logger.disabled
    reach_logger.disabled = True
    try:
        return entity_arrival_s(terrain, xy_m, speed_m_s=speed_m_s)
    finally:
        reach_logger.disabled = was


def timeline_figure(plan: Plan, terrain: Terrain) -> MplFigure | None:
    """Each vehicle's arrival at its station against the entity's earliest arrival there.

    For the containing phase: the vehicle arrives ``deploy + eta_s`` after
    the sighting (the deployment offset from ``close_time`` and
    ``bottleneck_eta_s``), the entity at the station's cell at
    :func:`geocage.reach.entity_arrival_s` (water paths at the entity's
    speed). A green bar: the vehicle is there first; red: the entity may be.
    None when the plan has no stations.
    """
    phase = wall_phase(plan)
    stations = sorted(phase.stations, key=lambda s: s.auv_id)
    if not stations or not phase.sightings or phase.entity_speed_m_s <= 0:
        return None
    sighting = phase.sightings[0]
    arrival = _quiet_arrival_s(terrain, (sighting.x_m, sighting.y_m), phase.entity_speed_m_s)
    offset = _deploy_offset_s(plan, phase)
    base = 0.0 if offset is None else offset
    fig = MplFigure(figsize=(9.5, max(2.6, 0.22 * len(stations) + 1.4)), layout="constrained")
    ax = fig.add_subplot()
    for y, s in enumerate(stations):
        row, col = terrain.rowcol(s.x_m, s.y_m)
        entity = float(arrival[row, col]) if terrain.contains(row, col) else math.nan
        vehicle = base + float(s.eta_s) if s.eta_s is not None else math.nan
        first = math.isfinite(entity) and vehicle <= entity
        if math.isfinite(entity) and math.isfinite(vehicle):
            ax.plot([vehicle, entity], [y, y], color="#2ca02c" if first else "#d62728", lw=3, alpha=0.6)
        ax.plot(
            vehicle,
            y,
            "o",
            color=phase_colours(0)["transit"],
            ms=6,
            label="vehicle arrives" if not y else None,
        )
        if math.isfinite(entity):
            ax.plot(entity, y, "D", color="#d62728", ms=5, label="entity may arrive" if not y else None)
    if offset is not None and offset > 0:
        ax.axvline(offset, color="0.4", ls="--", lw=1, label=f"deployment ({offset:,.0f} s)")
    ax.set_yticks(range(len(stations)), [f"AUV {s.auv_id}" for s in stations], fontsize=7)
    ax.invert_yaxis()
    ax.set_xlim(left=0)
    when = "after the sighting" if offset is not None else "after deployment"
    ax.set_xlabel(f"time {when} (s)")
    ax.set_title("Timeline: each vehicle at its station against the entity's earliest arrival", fontsize=10)
    ax.grid(alpha=0.3, axis="x")
    ax.legend(loc="lower right", fontsize=7.5, framealpha=0.9)
    return fig
