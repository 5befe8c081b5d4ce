"""Hand-built plans on a synthetic UTM terrain for the export and report tests.

The terrain is a 5 km x 6 km bowl in the Kattegat (EPSG:32632, around 56.0N
10.9E): a west coast, two islands that the cage rests on, a rock inside the
contaminated area (a hole in its polygon) and a patch of unknown water in the
south-east corner. Plans are built by hand, not by the pipeline, so that the
export tests depend on nothing but geocage.model and geocage.terrain.read.
"""

from __future__ import annotations

import math
from datetime import UTC, datetime, timedelta

import numpy as np
from shapely.geometry import LineString, MultiLineString, Point
from shapely.ops import linemerge, unary_union

from geocage.model import Plan, Sighting, Sphere, Station, Transit
from geocage.terrain import Terrain, make_terrain

CELL_SIZE_M = 25.0
ROWS, COLS = 200, 240
ORIGIN_XY_M = (618_000.0, 6_210_000.0)
SIGHTING_XY_M = (621_000.0, 6_207_500.0)
RING_RADIUS_M = 600.0
AREA_RADIUS_M = 400.0
SENSOR_RANGE_M = 300.0
FLEET_SPEED_M_S = 2.0
T0 = datetime(2026, 6, 1, 8, 0, tzinfo=UTC)

# (dx, dy, radius) of land blobs relative to the sighting, metres.
ISLANDS = (
    (600.0 * math.cos(math.radians(40)), 600.0 * math.sin(math.radians(40)), 150.0),
    (600.0 * math.cos(math.radians(220)), 600.0 * math.sin(math.radians(220)), 120.0),
)
ROCK = (150.0, -100.0, 60.0)
HARBOURS_XY_M = ((618_260.0, 6_208_600.0), (618_260.0, 6_206_300.0))


def _blobs() -> list[tuple[float, float, float]]:
    sx, sy = SIGHTING_XY_M
    return [(sx + dx, sy + dy, r) for dx, dy, r in (*ISLANDS, ROCK)]


def make_fixture_terrain() -> Terrain:
    """The synthetic bowl with coast, islands, a rock and unknown water."""
    x0, y0 = ORIGIN_XY_M
    cols, rows = np.meshgrid(np.arange(COLS) + 0.5, np.arange(ROWS) + 0.5)
    x = x0 + cols * CELL_SIZE_M
    y = y0 - rows * CELL_SIZE_M
    sx, sy = SIGHTING_XY_M
    r2 = (x - sx - 900.0) ** 2 + (y - sy + 500.0) ** 2  # the deepest point lies south-east
    depth = 6.0 + 54.0 * np.exp(-r2 / (2 * 1200.0**2))
    depth[x < x0 + 200.0] = -3.0  # west coast
    for bx, by, br in _blobs():
        depth[(x - bx) ** 2 + (y - by) ** 2 <= br**2] = -2.0
    depth[(rows > ROWS - 30) & (cols > COLS - 40)] = np.nan  # outside the survey
    return make_terrain(
        depth, cell_size_m=CELL_SIZE_M, origin_xy_m=ORIGIN_XY_M, crs=32632, source="fixture-bowl"
    )


def _land_polygons():
    return unary_union([Point(bx, by).buffer(br, 64) for bx, by, br in _blobs()])


def _containing_geometry():
    sx, sy = SIGHTING_XY_M
    ring = Point(sx, sy).buffer(RING_RADIUS_M, 128).exterior
    cage = linemerge(ring.difference(_land_polygons()))
    if not isinstance(cage, MultiLineString):
        raise RuntimeError("fixture cage should be two arcs")
    area = Point(sx, sy).buffer(AREA_RADIUS_M, 64).difference(_land_polygons())
    return cage, area


def _wall_area_m2(terrain: Terrain, lines) -> float:
    total = 0.0
    for part in lines.geoms if hasattr(lines, "geoms") else [lines]:
        d = np.linspace(0.0, part.length, 400)
        pts = [part.interpolate(v) for v in d]
        depth = terrain.depth_at([p.x for p in pts], [p.y for p in pts])
        total += float(np.trapezoid(np.nan_to_num(depth), d))
    return total


def _route(start_xyz, knots_xy, end_xyz, vertex_count: int = 40) -> np.ndarray:
    """A densely sampled 3-D path start -> knots -> end, descending linearly."""
    xy = np.array([start_xyz[:2], *knots_xy, end_xyz[:2]], dtype=float)
    seg = np.hypot(*np.diff(xy, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    t = np.linspace(0.0, s[-1], vertex_count)
    px = np.interp(t, s, xy[:, 0])
    py = np.interp(t, s, xy[:, 1])
    pz = np.interp(t, [0.0, s[-1]], [start_xyz[2], end_xyz[2]])
    return np.column_stack([px, py, pz])


def _transit(auv_id: int, path: np.ndarray) -> Transit:
    length_m = float(np.sum(np.linalg.norm(np.diff(path, axis=0), axis=1)))
    return Transit(auv_id=auv_id, path_xyz_m=path, length_m=length_m, eta_s=length_m / FLEET_SPEED_M_S)


def _in_water(terrain: Terrain, path: np.ndarray) -> bool:
    return bool(np.all(terrain.depth_at(path[:, 0], path[:, 1]) > 0))


def _water_route(terrain: Terrain, start_xyz, end_xyz) -> np.ndarray:
    """The first of a few hand-made knot patterns whose path stays in water."""
    kx, ky = start_xyz[0] + 700.0, start_xyz[1]
    for extra in ([], [(end_xyz[0] + 350.0, ky)], [(end_xyz[0] - 350.0, ky)]):
        path = _route(start_xyz, [(kx, ky), *extra], end_xyz)
        if _in_water(terrain, path):
            return path
    raise RuntimeError(f"fixture: no water route to {end_xyz}")


def _summary(cage_type, stations, transits, wall_area_m2, cage_length_m, margin_s) -> dict:
    bottleneck = max(t.eta_s for t in transits)
    return {
        "cage_type": cage_type,
        "auv_count": len(stations),
        "auvs_available": 6,
        "wall_area_m2": round(wall_area_m2, 1),
        "cage_length_m": round(cage_length_m, 1),
        "bottleneck_eta_s": round(bottleneck, 1),
        "containment_margin_s": round(margin_s, 1),
        "reachable": margin_s >= 0,
        "work_crs": "EPSG:32632",
        "inputs": {"bathymetry": {"name": "fixture-bowl", "sha256": "0" * 64}},
    }


def make_containing_plan(terrain: Terrain | None = None) -> Plan:
    """Six vehicles from two harbours holding stations on a two-arc cage."""
    terrain = terrain or make_fixture_terrain()
    cage, area = _containing_geometry()
    stations, transits = [], []
    auv_id = 1
    for arc in cage.geoms:
        for frac in (1 / 6, 1 / 2, 5 / 6):
            p = arc.interpolate(frac * arc.length)
            depth_m = round(0.5 * float(terrain.depth_at(p.x, p.y)[0]), 2)
            harbour = HARBOURS_XY_M[0] if p.y > SIGHTING_XY_M[1] else HARBOURS_XY_M[1]
            path = _water_route(terrain, (*harbour, 0.0), (p.x, p.y, depth_m))
            transit = _transit(auv_id, path)
            transits.append(transit)
            stations.append(
                Station(
                    auv_id=auv_id,
                    x_m=p.x,
                    y_m=p.y,
                    depth_m=depth_m,
                    sensor_range_m=SENSOR_RANGE_M,
                    cage_type="containing",
                    eta_s=transit.eta_s,
                )
            )
            auv_id += 1
    wall_area_m2 = _wall_area_m2(terrain, cage)
    bottleneck = max(t.eta_s for t in transits)
    margin_s = (RING_RADIUS_M - AREA_RADIUS_M) / 1.5
    sighting = Sighting(x_m=SIGHTING_XY_M[0], y_m=SIGHTING_XY_M[1], depth_m=20.0, time=T0, index=0)
    return Plan(
        crs=terrain.crs,
        cage_type="containing",
        sightings=(sighting,),
        contaminated_area=area,
        contaminated_at_time=T0 + timedelta(seconds=bottleneck),
        entity_speed_m_s=1.5,
        cage_lines=cage,
        wall_area_m2=wall_area_m2,
        cage_length_m=cage.length,
        stations=tuple(stations),
        transits=tuple(transits),
        summary=_summary("containing", stations, transits, wall_area_m2, cage.length, margin_s),
    )


def make_capturing_plan(terrain: Terrain | None = None) -> Plan:
    """Six vehicles on an octahedron around a second sighting (a capture sphere)."""
    terrain = terrain or make_fixture_terrain()
    containing = make_containing_plan(terrain)
    cx, cy = SIGHTING_XY_M[0] + 200.0, SIGHTING_XY_M[1] + 100.0
    centre_depth_m, radius_m, sensor_m = 28.0, 25.0, 18.0
    sphere = Sphere(
        centre_x_m=cx,
        centre_y_m=cy,
        centre_depth_m=centre_depth_m,
        radius_m=radius_m,
        time_to_capture_s=240.0,
    )
    offsets = ((1, 0, 0), (0, 1, 0), (-1, 0, 0), (0, -1, 0), (0, 0, -1), (0, 0, 1))
    stations, transits = [], []
    for old, (ox, oy, oz) in zip(containing.stations, offsets, strict=True):
        end = (cx + radius_m * ox, cy + radius_m * oy, centre_depth_m + radius_m * oz)
        path = _route((old.x_m, old.y_m, old.depth_m), [], end, vertex_count=12)
        transit = _transit(old.auv_id, path)
        transits.append(transit)
        stations.append(
            Station(
                auv_id=old.auv_id,
                x_m=end[0],
                y_m=end[1],
                depth_m=end[2],
                sensor_range_m=sensor_m,
                cage_type="capturing",
                eta_s=transit.eta_s,
            )
        )
    t1 = T0 + timedelta(minutes=90)
    sightings = (*containing.sightings, Sighting(x_m=cx, y_m=cy, depth_m=centre_depth_m, time=t1, index=1))
    equator = LineString(sphere.equator_xy_m())
    bottleneck = max(t.eta_s for t in transits)
    area = Point(cx, cy).buffer(1.5 * bottleneck * 0.05, 64)
    wall_area_m2 = 4 * math.pi * radius_m**2
    return Plan(
        crs=terrain.crs,
        cage_type="capturing",
        sightings=sightings,
        contaminated_area=area,
        contaminated_at_time=t1 + timedelta(seconds=bottleneck),
        entity_speed_m_s=1.5,
        cage_lines=equator,
        wall_area_m2=wall_area_m2,
        cage_length_m=equator.length,
        stations=tuple(stations),
        transits=tuple(transits),
        sphere=sphere,
        summary=_summary("capturing", stations, transits, wall_area_m2, equator.length, 30.0),
    )
