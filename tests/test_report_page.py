"""The report as a planner reads it: the decision header, the tables, the phase colours and the figures.

Hand-built plans (tests/_plan_fixtures.py) with summary.json figures set by
the test, so each assertion checks one thing the page must say: the
decision in words (red "Cannot close" with why and what would, and no
mission table then), AUVs used of available, the margin and its warning,
readable inputs and search tables (no raw JSON, ``cover_gap`` in percent),
a colour and a legend entry per phase, the vehicle starts, the escaped
``<title>``, and figures whose labels do not overlap.
"""

from __future__ import annotations

import dataclasses
import html
import itertools
import json
import re

import numpy as np
import pytest
from _plan_fixtures import make_capturing_plan, make_containing_plan, make_fixture_terrain
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.text import Text

from geocage.model import Station
from geocage.report import figures, tables
from geocage.report import page as report
from geocage.report.map import PHASE_COLOURS, vehicle_starts

SEARCH = [
    {"design_s": 600.0, "feasible": False, "stations": 4, "wall_area_m2": 3.0e5, "close_s": 900.0,
     "margin_s": -10.0},
    {"design_s": 960.0, "feasible": True, "stations": 6, "wall_area_m2": 2.0e5, "close_s": 1200.0,
     "margin_s": 100.0},
    {"design_s": 1500.0, "feasible": False, "note": "no vehicle can reach station(s) [3]"},
]  # fmt: skip


@pytest.fixture(scope="module")
def terrain():
    return make_fixture_terrain()


@pytest.fixture(scope="module")
def containing(terrain):
    return make_containing_plan(terrain)


def _with(plan, **summary):
    return dataclasses.replace(plan, summary={**plan.summary, **summary})


def _body(page: str) -> str:
    """The page without its scripts and styles: what a reader sees."""
    return re.sub(r"<(script|style)\b.*?</\1>", "", page, flags=re.S)


# ---------------------------------------------------------------- header


def test_header_says_the_decision_auvs_close_time_and_margin(containing, terrain):
    plan = _with(containing, decision="contain", close_time="2026-06-01T08:30:00Z", auvs_available=9)
    body = _body(report.report_html(plan, terrain))
    top = body[body.index("geocage-top") : body.index("folium-map")]  # the header comes before the map
    assert "Contain: the containing wall closes" in top
    assert "6 of 9 available" in top
    assert "2026-06-01T08:30:00Z (0:30:00 after the first sighting)" in top
    margin = plan.summary["containment_margin_s"]
    assert f"{margin:,.0f} s" in top
    assert "geocage-red" not in top and "Cannot close" not in body
    assert "<table class='geocage-vehicles'><caption>Vehicles</caption>" in body


def test_a_plan_that_cannot_close_gets_a_red_banner_why_and_what_would(containing, terrain):
    advice = "a fleet speed of at least 2.5 m/s (now 2.0) would close it"
    plan = _with(containing, reachable=False, containment_margin_s=-300.0, decision="wait", advice=advice)
    body = _body(report.report_html(plan, terrain))
    top = body[body.index("geocage-top") : body.index("folium-map")]
    assert "geocage-decision geocage-red" in top and "Cannot close" in top
    assert "closes 300 s (0:05:00) too late" in top
    assert html.escape(advice) in top
    assert "<caption>Vehicles</caption>" not in body  # no mission table pretending otherwise
    assert "not a mission to fly" in body


def test_unflyable_plan_and_structured_advice_are_read_defensively(containing, terrain):
    plan = _with(
        containing, flyable=False, terrain_conflicts=[{"auv_id": 2}, {"auv_id": 3}],
        advice={"message": "move the starts of AUV 2 and 3 off the rocks"},
    )  # fmt: skip
    top = tables.header_html(plan)
    assert tables.cannot_close(plan.summary)
    assert "Cannot close" in top and "terrain conflicts: 2" in top
    assert "move the starts of AUV 2 and 3 off the rocks" in top


@pytest.mark.parametrize("warning", [True, "margin 40 s is under 60 s"])
def test_margin_warning_is_shown_in_the_header(containing, warning):
    top = tables.header_html(_with(containing, margin_warning=warning))
    assert "geocage-warning" in top
    assert ("under 60 s" in top) and ("margin 40 s" in top or warning is True)
    assert "geocage-warning" not in tables.header_html(containing)


def test_title_is_escaped(containing, terrain):
    t = dataclasses.replace(terrain, source="a<b>&c.tif") if dataclasses.is_dataclass(terrain) else terrain
    page = report.report_html(containing, t)
    title = re.search(r"<title>(.*?)</title>", page, flags=re.S).group(1)
    assert "<b>" not in title
    assert html.unescape(title) == "geocage containing plan — a<b>&c.tif"


# ---------------------------------------------------------------- tables


def test_tables_have_no_raw_json_and_cover_gap_in_percent(containing, terrain):
    inputs = {
        "config": {"path": "/x/pipelines/a.toml", "sha256": "ab" * 32, "overrides": ["fleet.speed_m_s=3"]},
        "bathymetry": {"path": "/data/b.tif", "sha256": "cd" * 32},
    }
    plan = _with(containing, cover_gap=0.2608, inputs=inputs, search=SEARCH, design_time_s=960.0)
    body = _body(report.report_html(plan, terrain))
    assert "26.1 %" in body and ">0.3<" not in body
    assert '{"' not in body and "[{" not in body  # no JSON dumps anywhere
    for sha in ("ab" * 32, "cd" * 32):
        assert sha in body
    assert "/data/b.tif" in body and "fleet.speed_m_s=3" in body
    chosen = re.search(r"<tr class='geocage-chosen'>(.*?)</tr>", body).group(1)
    assert "960" in chosen and "chosen" in chosen and "200,000" in chosen
    assert body.count("geocage-chosen'") == 1
    assert "no vehicle can reach station(s) [3]" in body


# ---------------------------------------------------------------- phases, legend, starts


def test_each_phase_has_its_colour_and_legend_entry(containing, terrain):
    two = dataclasses.replace(make_capturing_plan(terrain), earlier=(containing,))
    page = report.report_html(two, terrain)
    for i, kind in enumerate(("containing", "capturing")):
        assert json.dumps(f"Cage — phase {i + 1} ({kind})") in page  # layer control
        assert json.dumps(f"Contaminated area — phase {i + 1} ({kind})") in page
        assert f"Phase {i + 1}: {kind}" in page  # legend
        for colour in PHASE_COLOURS[i].values():
            assert colour in page
    assert PHASE_COLOURS[0]["cage"] != PHASE_COLOURS[1]["cage"]
    for words in ("transit", "station (sensor disc centre)", "vehicle start", "sighting", "capture sphere"):
        assert words in page


def test_vehicle_starts_are_the_first_points_of_the_first_transits(containing, terrain):
    two = dataclasses.replace(make_capturing_plan(terrain), earlier=(containing,))
    starts = vehicle_starts(two)
    assert sorted(starts) == sorted(s.auv_id for s in containing.stations)
    for t in containing.transits:
        assert starts[t.auv_id] == pytest.approx(tuple(t.path_xyz_m[0]))
    page = report.report_html(containing, terrain)
    assert '"Vehicle starts"' in page
    assert len(re.findall(r"geocage-start geocage-start-\d+", page)) == len(containing.transits)


# ---------------------------------------------------------------- figures


def _label_boxes(fig):
    FigureCanvasAgg(fig).draw()
    renderer = fig.canvas.get_renderer()
    texts = [t for t in fig.axes[0].texts if (t.get_gid() or "").startswith("auv-label-")]
    return texts, [Text.get_window_extent(t, renderer) for t in texts]  # the text, not its leader line


def test_profile_labels_never_overlap_even_for_crowded_stations(containing, terrain):
    arc = containing.cage_lines.geoms[0]
    crowded = tuple(
        Station(auv_id=k + 1, x_m=p.x, y_m=p.y, depth_m=10.0, sensor_range_m=20.0, cage_type="containing",
                eta_s=100.0)
        for k in range(25)
        for p in [arc.interpolate(0.3 * arc.length + 15.0 * k)]
    )  # fmt: skip
    fig = report.depth_profile_figure(dataclasses.replace(containing, stations=crowded), terrain)
    texts, boxes = _label_boxes(fig)
    assert len(texts) == 25
    for i in range(len(boxes)):
        for j in range(i + 1, len(boxes)):
            assert not boxes[i].overlaps(boxes[j]), (texts[i].get_text(), texts[j].get_text())
    axes_box = fig.axes[0].get_window_extent()
    assert all(axes_box.y0 <= b.y0 and b.y1 <= axes_box.y1 for b in boxes)  # inside the figure's axes


def test_label_rows_keep_the_gap_within_a_row():
    positions = [0.0, 1.0, 2.0, 10.0, 10.5, 30.0]
    rows = figures.label_rows(positions, min_gap=5.0)
    assert rows == [0, 1, 2, 0, 1, 0]
    for r in set(rows):
        xs = sorted(x for x, k in zip(positions, rows, strict=True) if k == r)
        assert all(b - a >= 5.0 for a, b in itertools.pairwise(xs))


def test_search_figure_marks_the_chosen_design_time_and_feasibility():
    fig = figures.search_figure({"search": SEARCH, "design_time_s": 960.0})
    ax = fig.axes[0]
    chosen = [line for line in ax.lines if line.get_label().startswith("chosen")]
    assert len(chosen) == 1 and chosen[0].get_xdata()[0] == 960.0
    ok = next(line for line in ax.lines if line.get_label() == "stations (closes in time)")
    late = next(line for line in ax.lines if line.get_label() == "stations (too late)")
    assert list(ok.get_xdata()) == [960.0] and list(ok.get_ydata()) == [6.0]
    assert list(late.get_xdata()) == [600.0] and late.get_markerfacecolor() == "none"
    area = fig.axes[1]
    walls = {x: y for line in area.lines for x, y in zip(line.get_xdata(), line.get_ydata(), strict=True)}
    assert walls == {600.0: pytest.approx(0.3), 960.0: pytest.approx(0.2)}  # km²
    assert figures.search_figure({}) is None


def test_timeline_puts_each_vehicle_against_the_entity(containing, terrain):
    plan = _with(containing, close_time="2026-06-01T08:30:00Z")
    fig = figures.timeline_figure(plan, terrain)
    ax = fig.axes[0]
    vehicle = [line for line in ax.lines if line.get_marker() == "o"]
    entity = [line for line in ax.lines if line.get_marker() == "D"]
    stations = sorted(plan.stations, key=lambda s: s.auv_id)
    assert len(vehicle) == len(entity) == len(stations)
    deploy_s = 1800.0 - plan.summary["bottleneck_eta_s"]
    for line, s in zip(vehicle, stations, strict=True):
        assert line.get_xdata()[0] == pytest.approx(deploy_s + s.eta_s)
    sighting = plan.sightings[0]
    for line, s in zip(entity, stations, strict=True):
        # never earlier than the straight line at the entity's speed, less a cell's diagonal (the
        # arrival is per cell, and the sighting and the station lie anywhere in theirs)
        straight_m = np.hypot(s.x_m - sighting.x_m, s.y_m - sighting.y_m) - np.sqrt(2) * terrain.cell_size_m
        assert line.get_xdata()[0] >= straight_m / plan.entity_speed_m_s
    labels = [t.get_text() for t in ax.get_yticklabels()]
    assert labels == [f"AUV {s.auv_id}" for s in stations]


def test_an_unreachable_capture_is_said_to_leave_the_containing_plan(containing):
    plan = _with(containing, decision="contain", capture={"reachable": False, "radius_m": 40.0})
    top = tables.header_html(plan)
    assert "radius 40.0 m" in top and "the plan is the containing cage" in top
    assert "Contain:" in top
