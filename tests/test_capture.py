"""Tests of geocage.capture.planning: capturing spheres planned from given vehicle positions.

A synthetic basin 400 m deep (so a sphere of 50 m sensors fits in the water
column) with an island west of the sighting; the properties are exact
relations of the timing rule ``margin = enclosed radius - v_e (depart -
sighting + bottleneck) - position error``.
"""

from __future__ import annotations

from dataclasses import replace
from datetime import timedelta

import numpy as np
import pytest

from geocage.capture import (
    PLAN_CAPTURE,
    RUN_CAPTURE,
    capture_radius_m,
    plan_capture,
    plan_capture_from,
)
from geocage.capture.options import SPHERE_MAX_AUVS
from geocage.capture.planning import _cylinder_sizes
from geocage.config import load_config
from geocage.model import Sighting
from geocage.plan import CagePhase, prepare_scenario
from tests.test_simulate import X0, Y0, _write_scenario

CELL_M = 50.0
ROWS = COLS = 60
SIGHT_RC = (30, 34)
DEPTH_M = 400.0
RANGE_M = 50.0
V_E, V_P = 0.5, 2.0


def _xy(r: float, c: float) -> tuple[float, float]:
    return X0 + (c + 0.5) * CELL_M, Y0 - (r + 0.5) * CELL_M


@pytest.fixture(scope="module")
def scn(tmp_path_factory):
    depth = np.full((ROWS, COLS), DEPTH_M)
    depth[22:38, 20:26] = -4.0  # an island west of the sighting
    starts = [(5 + 2 * k, 50) for k in range(12)]
    path = _write_scenario(
        tmp_path_factory.mktemp("basin"), depth, CELL_M, SIGHT_RC, starts,
        entity_speed=V_E, fleet_speed=V_P, deploy="00:00", range_m=RANGE_M,
    )  # fmt: skip
    return prepare_scenario(load_config(path))


def _sighting(scn, depth_m: float = 100.0) -> Sighting:
    s0 = scn.sightings[0]
    return Sighting(s0.x_m, s0.y_m, depth_m, s0.time + timedelta(seconds=600), 1)


def _around(scn, n: int, distance_m: float) -> np.ndarray:
    """n vehicles on a circle of ``distance_m`` east of the island, at 50 m depth."""
    s = _sighting(scn)
    angle = np.linspace(-0.4 * np.pi, 0.4 * np.pi, n)
    return np.column_stack(
        [s.x_m + distance_m * np.cos(angle), s.y_m + distance_m * np.sin(angle), np.full(n, 50.0)]
    )


def test_vehicles_on_their_stations_close_at_once(scn):
    s = _sighting(scn)
    first = plan_capture_from(scn, _around(scn, 12, 400.0), s, sighting_s=600.0, policy=RUN_CAPTURE)
    stations = np.asarray(next(o for o in first.options if o.sphere.auvs == 12).placed.stations_xyd_m)
    order = np.random.default_rng(3).permutation(len(stations))
    at = plan_capture_from(scn, stations[order], s, sighting_s=600.0, policy=RUN_CAPTURE)
    whole = next(o for o in at.options if o.sphere.auvs == len(stations))
    assert whole.assignment.bottleneck_eta_s == 0.0
    assert whole.closes_in_time
    cfg = scn.config
    expected = whole.sphere.enclosed_radius_m - cfg.cage.margin_s * cfg.entity.speed_m_s
    assert whole.timing.margin_m == pytest.approx(expected, abs=1e-9)
    # each station gets the vehicle that stands on it
    assert np.array_equal(order[whole.assignment.station_vehicle], np.arange(len(stations)))


def test_leaving_later_costs_entity_speed_times_the_delay(scn):
    s, veh = _sighting(scn), _around(scn, 12, 300.0)
    now = plan_capture_from(scn, veh, s, sighting_s=600.0).options[0]
    later = plan_capture_from(scn, veh, s, sighting_s=600.0, depart_s=700.0).options[0]
    assert later.assignment.bottleneck_eta_s == now.assignment.bottleneck_eta_s
    assert later.timing.margin_m == pytest.approx(now.timing.margin_m - V_E * 100.0, abs=1e-9)


def test_far_vehicles_cannot_close_in_time(scn):
    s = _sighting(scn)
    far = plan_capture_from(scn, _around(scn, 12, 1400.0), s, sighting_s=600.0, policy=RUN_CAPTURE)
    assert not far.reachable and far.chosen is None
    assert far.best is not None and far.best.timing.margin_m < 0
    assert far.best.timing.margin_m == max(o.timing.margin_m for o in far.options if o.timing is not None)


def test_run_policy_chooses_the_largest_reachable_margin(scn):
    veh = _around(scn, 12, 100.0)
    found = plan_capture_from(scn, veh, _sighting(scn), sighting_s=600.0, policy=RUN_CAPTURE)
    sizes = [o.sphere.auvs for o in found.options]
    assert sizes == [k for k in RUN_CAPTURE.sizes if k <= len(veh)]
    assert found.reachable
    closing = [o for o in found.options if o.closes_in_time]
    assert 1 < len(closing) < len(found.options)  # small spheres are too tight, large ones hold
    assert found.chosen.timing.margin_m == max(o.timing.margin_m for o in closing)
    assert found.chosen.capture_radius_m == capture_radius_m(found.chosen.sphere, found.chosen.placed)
    assert found.chosen.time_to_capture_s == pytest.approx(
        (found.chosen.sphere.radius_m - found.chosen.capture_radius_m) / V_P
    )


def test_plan_policy_uses_one_whole_fleet_sphere_on_the_planning_range(scn):
    veh = _around(scn, 12, 250.0)
    found = plan_capture_from(scn, veh, _sighting(scn), sighting_s=600.0, policy=PLAN_CAPTURE)
    (option,) = found.options
    assert option.sphere.auvs == 12
    assert option.sphere.sensor_range_m == scn.config.sensor.planning_range_m
    assert found.reachable == option.timing.closes_in_time


def test_a_fleet_larger_than_the_point_table_flies_its_largest_sphere(scn):
    """Above SPHERE_MAX_AUVS vehicles the whole-fleet sphere has that many stations (the shipped
    table's; no fresh O(N^2) Thomson optimisation of thousands of points), and so has the
    largest cylinder tried."""
    veh = np.vstack([_around(scn, 150, 250.0), _around(scn, 150, 300.0)])
    found = plan_capture_from(scn, veh, _sighting(scn), sighting_s=600.0, policy=PLAN_CAPTURE)
    assert found.options[0].sphere.auvs == SPHERE_MAX_AUVS < len(veh)
    assert max(_cylinder_sizes(len(veh))) == SPHERE_MAX_AUVS
    assert _cylinder_sizes(30) == (4, 6, 8, 10, 12, 16, 20, 24, 30)  # a small fleet: as before


@pytest.mark.parametrize("depth_m", [0.0, 1000.0])
def test_a_sighting_at_the_surface_or_seabed_is_planned_inside_the_water(scn, depth_m):
    """A whale seen at the surface (or a depth below the seabed) still gets a capture plan."""
    veh = _around(scn, 12, 60.0)
    found = plan_capture_from(scn, veh, _sighting(scn, depth_m=depth_m), sighting_s=600.0)
    (option,) = found.options
    x, y, d = option.centre_xyz_m
    assert 0.0 < d < float(scn.terrain.depth_at(x, y)[0])
    assert option.timing is not None or "capture sphere leaks" in option.reason  # judged, not refused


def test_a_surface_sighting_moves_the_run_sphere_into_the_water(scn):
    veh = _around(scn, 12, 60.0)
    surface = plan_capture_from(scn, veh, _sighting(scn, depth_m=0.0), sighting_s=600.0, policy=RUN_CAPTURE)
    inside = plan_capture_from(scn, veh, _sighting(scn, depth_m=0.5), sighting_s=600.0, policy=RUN_CAPTURE)
    routed = 0
    for a, b in zip(surface.options, inside.options, strict=True):
        assert a.centre_xyz_m[2] == b.centre_xyz_m[2] == 0.5
        if a.routes is not None and b.routes is not None:  # the 0.5 m move joins the position error
            assert a.timing.margin_m == pytest.approx(b.timing.margin_m - 0.5, abs=1e-9)
            routed += 1
    assert routed >= 2


def test_no_sphere_over_land(scn):
    r, c = 30, 22  # on the island
    x, y = _xy(r, c)
    s = replace(_sighting(scn), x_m=x, y_m=y)
    found = plan_capture_from(scn, _around(scn, 12, 250.0), s, sighting_s=600.0, policy=RUN_CAPTURE)
    assert found.options == () and found.best is None and not found.reachable


def test_plan_capture_starts_the_vehicles_on_the_containing_cage(scn):
    s = _sighting(scn)
    starts = scn.starts_xyz_m
    later = replace(scn, sightings=(scn.sightings[0], s))
    holding = CagePhase.empty("containing", 0.0, None, reachable=True, close_s=0.0)
    phase = plan_capture(later, holding)  # no transits: the vehicles wait at their starts
    found = plan_capture_from(later, starts, s, sighting_s=600.0)
    option = found.options[0]
    assert phase.cage_type == "capturing" and phase.reachable == found.reachable
    assert phase.close_s == pytest.approx(600.0 + option.assignment.bottleneck_eta_s)
    assert np.array_equal(phase.stations_xyz_m, option.placed.stations_xyd_m)
    assert phase.extra["margin_m"] == option.timing.margin_m
