"""Tests of geocage.verify.check: independent re-check of written plans.

Every fixture folder is built here by writing plan.geojson, summary.json and
a GeoTIFF by hand (nothing from the placement code), so the checks prove the
verifier on geometry whose answer is known.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pyproj import Transformer

from geocage.errors import InputError
from geocage.verify import VerifyResult, verify_plan

CRS_EPSG = 32632
ORIGIN = (500_000.0, 6_200_000.0)  # north-west corner of every synthetic grid
CELL_M = 50.0
TO_LONLAT = Transformer.from_crs(CRS_EPSG, 4326, always_xy=True)


# ---------------------------------------------------------------- fixture writers


def sha256_file(path: Path) -> str:
    """The checksum summary.json records (computed here: the fixtures use no geocage stage)."""
    import hashlib

    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def xy(east_m: float, south_m: float) -> tuple[float, float]:
    """Work-CRS point from offsets east of and south of the grid's NW corner."""
    return ORIGIN[0] + east_m, ORIGIN[1] - south_m


def lonlat(x: float, y: float) -> list[float]:
    lon, lat = TO_LONLAT.transform(x, y)
    return [float(lon), float(lat)]


def write_tif(path: Path, depth: np.ndarray) -> Path:
    """Depth raster (positive down, 0 = land, NaN = nodata) in EPSG:32632."""
    import rasterio
    from affine import Affine

    with rasterio.open(
        path,
        "w",
        driver="GTiff",
        width=depth.shape[1],
        height=depth.shape[0],
        count=1,
        dtype="float32",
        crs=f"EPSG:{CRS_EPSG}",
        transform=Affine(CELL_M, 0, ORIGIN[0], 0, -CELL_M, ORIGIN[1]),
        nodata=np.nan,
    ) as ds:
        ds.write(depth.astype("float32"), 1)
    return path


def sphere_station(x: float, y: float, depth_m: float, range_m: float, auv: int, cage="containing"):
    return {"xyz": (x, y, depth_m), "range_m": range_m, "auv_id": auv, "cage_type": cage}


def cone_station(x, y, depth_m, range_m, auv, vehicle_xyz, height_m):
    out = sphere_station(x, y, depth_m, range_m, auv)
    out.update(vehicle=vehicle_xyz, height_m=height_m)
    return out


def _feature(geometry: dict, **props) -> dict:
    return {"type": "Feature", "geometry": geometry, "properties": props}


def _ring_coords(points) -> list[list[float]]:
    return [lonlat(*p) for p in points]


T0 = "2026-06-01T08:00:00Z"
ENTITY_M_S = 0.001  # the recomputed contaminated set stays around the sighting: the area drives the test
FLEET_M_S = 2.0


def _toml_point(x: float, y: float, depth_m: float, time: str | None = None) -> str:
    lon, lat = lonlat(x, y)
    extra = f', time = "{time}"' if time else ""
    return f"{{ lon = {float(lon)!r}, lat = {float(lat)!r}, depth_m = {float(depth_m)!r}{extra} }}"


def write_config(
    path: Path,
    tif: Path,
    *,
    sightings: list[tuple[float, float, float, str]],
    starts: list[tuple[float, float, float]],
    shape: str,
    range_m: float,
    height_m: float | None,
    nodata: str,
    entity_m_s: float = ENTITY_M_S,
    fleet_m_s: float = FLEET_M_S,
    deploy: str = T0,
) -> Path:
    """A scenario TOML as CONTRACT.md describes it (station keeping 0: the sensors are as drawn)."""
    cone = f"cone_height_m = {height_m!r}\n" if shape == "cone" else ""
    text = (
        f'name = "synthetic"\n[terrain]\nbathymetry = "{tif.resolve()}"\n'
        f'values = "depth"\nnodata = "{nodata}"\n'
        f"[entity]\nspeed_m_s = {entity_m_s!r}\nsightings = [\n"
        + "".join(f"  {_toml_point(x, y, d, t)},\n" for x, y, d, t in sightings)
        + f']\n[fleet]\nspeed_m_s = {fleet_m_s!r}\ndeploy_time = "{deploy}"\nstarts = [\n'
        + "".join(f"  {_toml_point(x, y, d)},\n" for x, y, d in starts)
        + f']\n[sensor]\nshape = "{shape}"\nrange_m = {range_m!r}\n{cone}station_keeping_m = 0.0\n'
    )
    path.write_text(text)
    return path


def write_plan(
    folder: Path,
    tif: Path,
    stations: list[dict],
    area: list[tuple[float, float]],
    *,
    cage_line: list[tuple[float, float]] | None = None,
    cage_type: str = "containing",
    sighting_xyz: tuple[float, float, float] | None = None,
    nodata: str = "land",
    entity_m_s: float = ENTITY_M_S,
) -> Path:
    """Write plan.geojson + summary.json the way CONTRACT.md describes them, and their config.

    Every vehicle starts at the surface above where it holds and flies straight
    down at FLEET_M_S from the deployment (the first sighting); the config sits
    beside the folder (``<folder>.toml``).
    """
    folder.mkdir(parents=True, exist_ok=True)
    if sighting_xyz is None:
        ring = np.array(area)
        sighting_xyz = (float(ring[:, 0].mean()), float(ring[:, 1].mean()), 1.0)
    sx, sy, sd = sighting_xyz
    feats = [
        _feature({"type": "Point", "coordinates": [*lonlat(sx, sy), -sd]}, kind="sighting", index=0, time=T0)
    ]
    ring = [*list(area), area[0]]
    feats.append(_feature({"type": "Polygon", "coordinates": [_ring_coords(ring)]}, kind="contaminated_area"))
    if cage_line:
        geom = {"type": "LineString", "coordinates": _ring_coords(cage_line)}
        feats.append(_feature(geom, kind="cage", cage_type=cage_type))
    top = max([s["auv_id"] for s in stations], default=0)
    starts = [(sx, sy, 0.0)] * top
    shape = "sphere"
    for s in stations:
        x, y, d = s["xyz"]
        hold = s.get("vehicle", s["xyz"])
        length = float(hold[2])
        eta = length / FLEET_M_S
        starts[s["auv_id"] - 1] = (hold[0], hold[1], 0.0)
        props = {
            "kind": "station",
            "auv_id": s["auv_id"],
            "depth_m": d,
            "sensor_range_m": s["range_m"],
            "eta_s": eta,
            "cage_type": s.get("cage_type", cage_type),
        }
        if "vehicle" in s:
            vx, vy, vd = s["vehicle"]
            props.update(vehicle=[*lonlat(vx, vy), -vd], sensor_shape="cone", cone_height_m=s["height_m"])
            shape = "cone"
        else:
            props["sensor_shape"] = "sphere"
        feats.append(_feature({"type": "Point", "coordinates": [*lonlat(x, y), -d]}, **props))
        path = [[*lonlat(hold[0], hold[1]), 0.0], [*lonlat(hold[0], hold[1]), -float(hold[2])]]
        feats.append(
            _feature(
                {"type": "LineString", "coordinates": path},
                kind="transit",
                auv_id=s["auv_id"],
                length_m=length,
                eta_s=eta,
            )
        )
    (folder / "plan.geojson").write_text(json.dumps({"type": "FeatureCollection", "features": feats}))
    ranges = {s["range_m"] for s in stations} or {150.0}
    heights = {s.get("height_m") for s in stations}
    config = write_config(
        folder.with_suffix(".toml"),
        tif,
        sightings=[(sx, sy, sd, T0)],
        starts=starts or [(sx, sy, 0.0)],
        shape=shape,
        range_m=ranges.pop(),
        height_m=heights.pop() if shape == "cone" else None,
        nodata=nodata,
        entity_m_s=entity_m_s,
    )
    summary = {
        "cage_type": cage_type,
        "work_crs": f"EPSG:{CRS_EPSG}",
        "sensor_shape": shape,
        "inputs": {
            "config": {"path": str(config.resolve()), "sha256": sha256_file(config)},
            "bathymetry": {"path": str(tif.resolve()), "sha256": sha256_file(tif)},
            "coastline": None,
        },
        "terrain_options": {"values": "depth", "nodata": nodata, "work_crs": None},
    }
    (folder / "summary.json").write_text(json.dumps(summary))
    write_missions(folder)
    return folder


def _qgc_nav(command: int, lon: float, lat: float, alt: float, hold_s: float = 0.0) -> dict:
    return {
        "Altitude": alt, "AltitudeMode": 1, "autoContinue": True, "command": command, "frame": 3,
        "params": [hold_s, 2.0, 0, None, lat, lon, alt], "type": "SimpleItem",
    }  # fmt: skip


def write_missions(folder: Path, *, fleet_m_s: float = FLEET_M_S) -> None:
    """Write mission-auv<K>.plan and routes.gpx as CONTRACT.md describes them, from plan.geojson.

    Each vehicle flies its transit (every vertex a waypoint) to where it holds
    (the cone's vehicle, else the station) at ``fleet_m_s`` and loiters there; a
    plan with stations of two cage types gets phase1-contain/ and phase2-capture/.
    """
    for old in [*folder.rglob("*.plan"), folder / "routes.gpx"]:
        old.unlink(missing_ok=True)
    feats = json.loads((folder / "plan.geojson").read_text())["features"]
    stations = [f for f in feats if f["properties"].get("kind") == "station"]
    transits = [f for f in feats if f["properties"].get("kind") == "transit"]
    cages = list(dict.fromkeys(f["properties"].get("cage_type", "containing") for f in stations))
    cages.sort(key=lambda c: c != "containing")
    rtes, used = [], set()
    for number, cage in enumerate(cages, start=1):
        label = f"phase{number}-{'contain' if cage == 'containing' else 'capture'}"
        sub = folder / label if len(cages) > 1 else folder
        sub.mkdir(exist_ok=True)
        for f in (f for f in stations if f["properties"].get("cage_type", "containing") == cage):
            props = f["properties"]
            hold = props.get("vehicle") or f["geometry"]["coordinates"]
            tr = next(
                t for k, t in enumerate(transits)
                if k not in used and t["properties"]["auv_id"] == props["auv_id"]
            )  # fmt: skip
            used.add(transits.index(tr))
            path = [*tr["geometry"]["coordinates"][:-1], hold]
            items = [
                {"command": 178, "frame": 0, "params": [1, fleet_m_s, -1, 0, 0, 0, 0], "type": "SimpleItem"}
            ]
            items += [_qgc_nav(16, *p[:2], p[2] if len(p) > 2 else 0.0) for p in path[1:]]
            items.append(_qgc_nav(17, *hold[:2], hold[2]))
            home = [path[0][1], path[0][0], 0]
            doc = {"fileType": "Plan", "mission": {"items": items, "plannedHomePosition": home}, "version": 1}
            (sub / f"mission-auv{props['auv_id']}.plan").write_text(json.dumps(doc))
            name = f"auv{props['auv_id']}" + (f"-{label}" if len(cages) > 1 else "")
            pts = "".join(
                f'<rtept lat="{p[1]}" lon="{p[0]}"><ele>{p[2] if len(p) > 2 else 0.0}</ele></rtept>'
                for p in path
            )
            rtes.append(f"<rte><name>{name}</name>{pts}</rte>")
    gpx = '<gpx xmlns="http://www.topografix.com/GPX/1/1" version="1.1">' + "".join(rtes) + "</gpx>"
    (folder / "routes.gpx").write_text(gpx)


# ---------------------------------------------------------------- scenarios


def ring_scenario(tmp_path: Path, *, count: int = 22, radius_m: float = 700.0, range_m: float = 150.0):
    """Flat 20 m seabed, 3 km square; a ring of sphere stations around a central sighting."""
    depth = np.full((60, 60), 20.0)
    tif = write_tif(tmp_path / "flat.tif", depth)
    cx, cy = xy(1500.0, 1500.0)
    angles = np.arange(count) * 2 * math.pi / count
    stations = [
        sphere_station(cx + radius_m * math.cos(a), cy + radius_m * math.sin(a), 10.0, range_m, k + 1)
        for k, a in enumerate(angles)
    ]
    area = [(cx + 400 * math.cos(a), cy + 400 * math.sin(a)) for a in np.linspace(0, 2 * math.pi, 32)[:-1]]
    line = [
        (cx + radius_m * math.cos(a), cy + radius_m * math.sin(a)) for a in np.linspace(0, 2 * math.pi, 65)
    ]
    return tif, stations, area, line, (cx, cy, 10.0)


def test_ring_of_spheres_closes(tmp_path):
    tif, stations, area, line, sighting = ring_scenario(tmp_path)
    folder = write_plan(tmp_path / "plan", tif, stations, area, cage_line=line, sighting_xyz=sighting)
    result = verify_plan(folder)
    assert isinstance(result, VerifyResult)
    assert result.closed, result.message
    assert result.status == "closed"
    assert result.station_count == 22
    assert result.voxel_size_m <= 150.0 / 3
    assert result.checked_voxels > 0
    assert result.leak_lon is None and result.leak_depth_m is None


def _distance_m(result: VerifyResult, x: float, y: float) -> float:
    to_work = Transformer.from_crs(4326, CRS_EPSG, always_xy=True)
    lx, ly = to_work.transform(result.leak_lon, result.leak_lat)
    return math.hypot(lx - x, ly - y)


def test_ring_without_any_one_station_leaks_there(tmp_path):
    tif, stations, area, line, sighting = ring_scenario(tmp_path)
    for k, gone in enumerate(stations):
        rest = stations[:k] + stations[k + 1 :]
        folder = write_plan(tmp_path / f"minus{k}", tif, rest, area, cage_line=line, sighting_xyz=sighting)
        result = verify_plan(folder)
        assert not result.closed, f"station {k} removed: {result.message}"
        assert result.status == "leak"
        assert result.exit_kind == "map edge"
        assert result.leak_voxel_count > 0
        assert result.message.startswith("LEAK")
        # The gap opens where the station was: 200 m between neighbours, 150 m range.
        assert _distance_m(result, *gone["xyz"][:2]) < 120.0, result.message
        assert 0.0 <= result.leak_depth_m <= 20.0


def test_ring_station_moved_beyond_its_slack_leaks(tmp_path):
    tif, stations, area, line, sighting = ring_scenario(tmp_path)
    cx, cy, _ = sighting

    def moved(outward_m: float, **options) -> VerifyResult:
        x, y, d = stations[5]["xyz"]
        scale = (math.hypot(x - cx, y - cy) + outward_m) / math.hypot(x - cx, y - cy)
        shifted = dict(stations[5], xyz=(cx + (x - cx) * scale, cy + (y - cy) * scale, d))
        folder = write_plan(
            tmp_path / f"out{outward_m:.0f}",
            tif,
            [*stations[:5], shifted, *stations[6:]],
            area,
            cage_line=line,
            sighting_xyz=sighting,
        )
        return verify_plan(folder, **options)

    # Neighbours 200 m apart with 150 m balls: a station may drift ~60 m off the
    # ring before the wall opens (the lenses with its neighbours stay >= 2 voxels thick).
    assert moved(20.0).closed
    # 250 m out: a 20 m gap to each neighbour, thinner than a 25 m voxel ...
    near = moved(250.0, refine=False)
    assert not near.closed and near.status == "unresolved"
    assert near.message.startswith("UNRESOLVED")
    # ... which finer voxels resolve into a leak.
    refined = moved(250.0)
    assert not refined.closed and refined.status == "leak"
    assert refined.voxel_size_m < near.voxel_size_m
    far = moved(400.0, refine=False)
    assert not far.closed and far.status == "leak"
    assert _distance_m(far, *stations[5]["xyz"][:2]) < 150.0


def test_ring_spacing_at_the_limit_is_not_claimed_closed(tmp_path):
    # Chord just over 2 r = 300 m: neighbouring balls miss by 1.5 m, a gap far
    # thinner than a voxel. Never "closed"; the optimistic re-check calls it unresolved.
    tif, stations, area, line, sighting = ring_scenario(tmp_path, count=15, radius_m=725.0)
    chord = 2 * 725.0 * math.sin(math.pi / 15)
    assert chord > 300.0
    folder = write_plan(tmp_path / "plan", tif, stations, area, cage_line=line, sighting_xyz=sighting)
    result = verify_plan(folder, refine=False)
    assert not result.closed
    assert result.status == "unresolved"
    # Refining stops at the voxel budget, still unresolved, never closed.
    refined = verify_plan(folder, max_voxels=200_000)
    assert not refined.closed and refined.status == "unresolved"
    assert refined.voxel_size_m < result.voxel_size_m


# Stations 200-210 m apart along the bay's wall; the end ones 20 m off the shore.
WALL_YS = [520.0, 720.0, 920.0, 1120.0, 1330.0, 1670.0, 1870.0, 2070.0, 2280.0, 2480.0]


def test_contaminated_area_reaching_past_the_wall_is_a_spill(tmp_path):
    tif, stations, _, line, sighting = ring_scenario(tmp_path)
    cx, cy, _ = sighting
    big = [(cx + 900 * math.cos(a), cy + 900 * math.sin(a)) for a in np.linspace(0, 2 * math.pi, 32)[:-1]]
    result = verify_plan(write_plan(tmp_path / "big", tif, stations, big, cage_line=line))
    assert not result.closed and result.status == "leak" and result.leak_kind == "spill"
    assert "does not hold the contaminated area" in result.message
    # The reported place lies in the area beyond the wall (ring 700 m, balls 150 m).
    to_work = Transformer.from_crs(4326, CRS_EPSG, always_xy=True)
    lx, ly = to_work.transform(result.leak_lon, result.leak_lat)
    assert 700.0 < math.hypot(lx - cx, ly - cy) <= 900.0


def bay_scenario(tmp_path: Path, *, unknown_east: bool = False, channel: str | None = None):
    """A bay open to the east, closed by a wall at x = 2000 m that rests on an island.

    Land: rows 0-9 (north), 50-59 (south), cols 0-9 (west). Island: rows 27-32,
    cols 38-41. The wall runs from the north shore (y = 500 m) to the island
    (1350 m) and from the island (1650 m) to the south shore (2500 m).
    """
    depth = np.full((60, 80), 20.0)
    depth[:10, :] = 0.0
    depth[50:, :] = 0.0
    depth[:, :10] = 0.0
    depth[27:33, 38:42] = 0.0
    if unknown_east:
        depth[10:50, 70:] = np.nan
    if channel == "open":  # a one-cell channel from the bay through the west land to the frame
        depth[30, :10] = 20.0
    elif channel == "dead_end":
        depth[30, 2:10] = 20.0
    tif = write_tif(tmp_path / f"bay-{unknown_east}-{channel}.tif", depth)
    x = 2000.0
    ys = WALL_YS
    walls = [(x, y) for y in ys]
    area = [xy(700, 800), xy(1700, 800), xy(1700, 2200), xy(700, 2200)]
    line = [xy(x, 500.0), xy(x, 2500.0)]
    return tif, walls, area, line


def _bay_spheres(walls):
    return [sphere_station(*xy(ex, sy), 10.0, 150.0, k + 1) for k, (ex, sy) in enumerate(walls)]


def test_bay_wall_resting_on_island_closes_and_each_removal_leaks(tmp_path):
    tif, walls, area, line = bay_scenario(tmp_path)
    stations = _bay_spheres(walls)
    result = verify_plan(write_plan(tmp_path / "full", tif, stations, area, cage_line=line))
    assert result.closed, result.message
    for k, gone in enumerate(stations):
        rest = stations[:k] + stations[k + 1 :]
        res = verify_plan(write_plan(tmp_path / f"minus{k}", tif, rest, area, cage_line=line))
        assert not res.closed, f"station {k}: {res.message}"
        assert res.status == "leak"
        assert _distance_m(res, *gone["xyz"][:2]) < 170.0, res.message


def _bay_cones(height_m: float = 300.0, pulled_back: dict[int, float] | None = None):
    """Cones looking east at their discs on the wall x = 2000 m from vehicles height_m west of it."""
    pulled_back = pulled_back or {}
    return [
        cone_station(
            *xy(2000.0, y),
            10.0,
            150.0,
            k + 1,
            (*xy(2000.0 - height_m - pulled_back.get(k, 0.0), y), 10.0),
            height_m,
        )
        for k, y in enumerate(WALL_YS)
    ]


def test_bay_cone_wall_closes_and_each_removal_leaks(tmp_path):
    tif, _, area, line = bay_scenario(tmp_path)
    stations = _bay_cones()
    result = verify_plan(write_plan(tmp_path / "full", tif, stations, area, cage_line=line))
    assert result.closed, result.message
    for k in range(len(stations)):
        rest = stations[:k] + stations[k + 1 :]
        res = verify_plan(write_plan(tmp_path / f"minus{k}", tif, rest, area, cage_line=line))
        assert not res.closed, f"cone {k}: {res.message}"
        assert res.status == "leak"
        assert _distance_m(res, *stations[k]["xyz"][:2]) < 170.0, res.message


def test_cone_pulled_back_from_its_disc_leaks(tmp_path):
    tif, _, area, line = bay_scenario(tmp_path)
    # Vehicle 7 backs off 400 m: its 300 m cone ends 400 m short of the wall,
    # behind its neighbours' apexes, and leaves a 110 m gap in the wall.
    stations = _bay_cones(pulled_back={7: 400.0})
    res = verify_plan(write_plan(tmp_path / "far", tif, stations, area, cage_line=line))
    assert not res.closed
    assert res.status == "leak"
    assert _distance_m(res, *stations[7]["xyz"][:2]) < 170.0


def test_thin_cone_wall_is_unresolved_at_coarse_voxels_and_closed_at_fine(tmp_path):
    # Cones 30 m high: the wall of cones is at most 30 m thick and only a few
    # metres at the disc rims; 25 m voxels cannot prove it, 2.5 m voxels can.
    tif, _, area, line = bay_scenario(tmp_path)
    folder = write_plan(tmp_path / "thin", tif, _bay_cones(height_m=30.0), area, cage_line=line)
    coarse = verify_plan(folder, voxel_size_m=25.0, refine=False)
    assert not coarse.closed and coarse.status == "unresolved"
    fine = verify_plan(folder, voxel_size_m=25.0)
    assert fine.closed, fine.message
    assert fine.voxel_size_m < 25.0


def test_unknown_water_inside_the_cage_is_an_exit(tmp_path):
    depth = np.full((60, 60), 20.0)
    depth[29:31, 29:31] = np.nan
    tif = write_tif(tmp_path / "hole.tif", depth)
    _, stations, area, line, _sighting = ring_scenario(tmp_path)
    folder = write_plan(tmp_path / "plan", tif, stations, area, cage_line=line, nodata="unknown")
    result = verify_plan(folder)
    assert not result.closed
    assert result.status == "leak"
    assert result.exit_kind == "unknown water"


def test_unknown_water_outside_a_closed_cage_does_no_harm(tmp_path):
    tif, walls, area, line = bay_scenario(tmp_path, unknown_east=True)
    folder = write_plan(tmp_path / "plan", tif, _bay_spheres(walls), area, cage_line=line, nodata="unknown")
    assert verify_plan(folder).closed
    leaky = write_plan(
        tmp_path / "leaky", tif, _bay_spheres(walls)[1:], area, cage_line=line, nodata="unknown"
    )
    result = verify_plan(leaky)
    assert not result.closed
    assert result.exit_kind in ("unknown water", "map edge")


def test_back_door_outside_the_fine_window_is_found(tmp_path):
    # The wall closes the bay's mouth, but a channel far west of the stations
    # (outside the fine window, checked in 2-D) reaches the map edge.
    tif, walls, area, line = bay_scenario(tmp_path, channel="open")
    result = verify_plan(write_plan(tmp_path / "open", tif, _bay_spheres(walls), area, cage_line=line))
    assert not result.closed
    assert result.exit_kind == "map edge" and result.leak_kind == "around"
    assert "bypassed" in result.message
    to_work = Transformer.from_crs(4326, CRS_EPSG, always_xy=True)
    ex, ey = to_work.transform(result.exit_lon, result.exit_lat)
    assert ex - ORIGIN[0] < CELL_M and abs((ORIGIN[1] - ey) - 30.5 * CELL_M) < CELL_M
    tif2, walls, area, line = bay_scenario(tmp_path, channel="dead_end")
    assert verify_plan(write_plan(tmp_path / "dead", tif2, _bay_spheres(walls), area, cage_line=line)).closed


def test_diagonal_land_corner_does_not_leak_but_a_side_does(tmp_path):
    # A basin closed by land except at one cell corner: land is solid and water
    # joins only across cell sides (as in the grid graph), so the corner is shut.
    depth = np.zeros((40, 40))
    depth[5:20, 5:20] = 20.0  # basin
    depth[20:35, 20:35] = 20.0  # open sea, touching the basin at one corner
    depth[20:35, 35:] = 20.0  # sea reaches the east frame
    tif = write_tif(tmp_path / "corner.tif", depth)
    station = [sphere_station(*xy(300.0, 300.0), 10.0, 100.0, 1)]
    area = [xy(400, 400), xy(900, 400), xy(900, 900), xy(400, 900)]
    assert verify_plan(write_plan(tmp_path / "corner", tif, station, area)).closed
    depth[20, 19] = 20.0  # now the basin and the sea share a cell side
    tif2 = write_tif(tmp_path / "side.tif", depth)
    result = verify_plan(write_plan(tmp_path / "side", tif2, station, area))
    assert not result.closed


def test_capturing_sphere_in_shallow_water_closed_by_surface_and_seabed(tmp_path):
    tif, stations, area, _line, sighting = ring_scenario(tmp_path)
    capture = [dict(s, cage_type="capturing") for s in stations]
    folder = write_plan(tmp_path / "cap", tif, capture, area, cage_type="capturing", sighting_xyz=sighting)
    result = verify_plan(folder)
    assert result.closed, result.message
    assert result.cage_type == "capturing"
    folder = write_plan(
        tmp_path / "cap-1", tif, capture[1:], area, cage_type="capturing", sighting_xyz=sighting
    )
    assert not verify_plan(folder).closed


def icosahedron() -> np.ndarray:
    """The 12 unit vertices of a regular icosahedron."""
    g = (1 + 5**0.5) / 2
    v = [(-1, g, 0), (1, g, 0), (-1, -g, 0), (1, -g, 0), (0, -1, g), (0, 1, g)]
    v += [(0, -1, -g), (0, 1, -g), (g, 0, -1), (g, 0, 1), (-g, 0, -1), (-g, 0, 1)]
    pts = np.array(v, dtype=float)
    return pts / np.linalg.norm(pts, axis=1, keepdims=True)


def test_capturing_icosahedron_in_deep_water(tmp_path):
    depth = np.full((80, 80), 1600.0)
    tif = write_tif(tmp_path / "deep.tif", depth)
    centre = np.array([*xy(2000.0, 2000.0), 800.0])
    radius = 600.0
    unit = icosahedron()
    # Covering radius of the icosahedron (chord to a face centre), measured.
    faces = unit[[0, 11, 5]].mean(axis=0)
    covering = float(np.linalg.norm(faces / np.linalg.norm(faces) - unit[0])) * radius
    range_m = 1.15 * covering
    pts = centre + radius * unit
    stations = [sphere_station(*p, range_m, k + 1, cage="capturing") for k, p in enumerate(pts)]
    area = [(centre[0] + 30 * math.cos(a), centre[1] + 30 * math.sin(a)) for a in np.linspace(0, 6.2, 24)]
    cap = {"cage_type": "capturing", "sighting_xyz": tuple(centre)}
    result = verify_plan(write_plan(tmp_path / "cap", tif, stations, area, **cap))
    assert result.closed, result.message
    for k in (0, 4, 8):
        others = np.delete(pts, k, axis=0)
        assert np.min(np.linalg.norm(others - pts[k], axis=1)) > range_m  # a hole must open
        rest = stations[:k] + stations[k + 1 :]
        res = verify_plan(write_plan(tmp_path / f"cap{k}", tif, rest, area, **cap))
        assert not res.closed and res.status == "leak", res.message
        to_work = Transformer.from_crs(4326, CRS_EPSG, always_xy=True)
        hole = np.array([*to_work.transform(res.leak_lon, res.leak_lat), res.leak_depth_m])
        assert np.linalg.norm(hole - pts[k]) < 0.5 * range_m, (hole - pts[k], res.message)


# ---------------------------------------------------------------- bad input


@pytest.fixture
def ring_plan(tmp_path) -> Path:
    tif, stations, area, line, sighting = ring_scenario(tmp_path)
    return write_plan(tmp_path / "plan", tif, stations, area, cage_line=line, sighting_xyz=sighting)


def _rewrite(folder: Path, name: str, edit) -> None:
    path = folder / name
    path.write_text(json.dumps(edit(json.loads(path.read_text()))))


def test_missing_folder_and_files(tmp_path, ring_plan):
    with pytest.raises(
        InputError, match=r"plan folder .* does not exist; give a folder written by geocage plan"
    ):
        verify_plan(tmp_path / "nowhere")
    (ring_plan / "plan.geojson").unlink()
    with pytest.raises(
        InputError, match=r"plan\.geojson does not exist; give a folder written by geocage plan"
    ):
        verify_plan(ring_plan)
    (ring_plan / "summary.json").unlink()
    with pytest.raises(InputError, match=r"summary\.json does not exist"):
        verify_plan(ring_plan)


def test_broken_json_names_the_file(ring_plan):
    (ring_plan / "plan.geojson").write_text("{not json")
    with pytest.raises(InputError, match=r"plan\.geojson is not valid JSON .*re-run geocage plan"):
        verify_plan(ring_plan)


def test_plan_without_stations(ring_plan):
    def drop(doc):
        doc["features"] = [f for f in doc["features"] if f["properties"]["kind"] != "station"]
        return doc

    _rewrite(ring_plan, "plan.geojson", drop)
    with pytest.raises(InputError, match=r"plan\.geojson has no station features; nothing to verify"):
        verify_plan(ring_plan)


def test_plan_without_contaminated_area(ring_plan):
    def drop(doc):
        doc["features"] = [f for f in doc["features"] if f["properties"]["kind"] != "contaminated_area"]
        return doc

    _rewrite(ring_plan, "plan.geojson", drop)
    result = verify_plan(ring_plan)
    assert not result.closed and result.status == "mismatch"
    assert "MISMATCH: plan.geojson has no contaminated area for the containing cage" in result.message


def test_changed_or_missing_terrain(ring_plan):
    tif = Path(json.loads((ring_plan / "summary.json").read_text())["inputs"]["bathymetry"]["path"])
    write_tif(tif, np.full((60, 60), 25.0))
    with pytest.raises(
        InputError, match=r"bathymetry file .*flat\.tif has changed since the plan was written"
    ):
        verify_plan(ring_plan)
    tif.unlink()
    with pytest.raises(
        InputError, match=r"bathymetry file .*flat\.tif named in .* does not exist; restore it"
    ):
        verify_plan(ring_plan)


def test_summary_without_inputs_or_with_a_bad_crs(ring_plan):
    original = json.loads((ring_plan / "summary.json").read_text())
    _rewrite(ring_plan, "summary.json", lambda d: {k: v for k, v in d.items() if k != "inputs"})
    with pytest.raises(InputError, match=r"summary\.json: inputs is missing"):
        verify_plan(ring_plan)
    _rewrite(ring_plan, "summary.json", lambda d: {**original, "work_crs": "EPSG:999999"})
    with pytest.raises(
        InputError, match=r"summary\.json: work_crs = 'EPSG:999999' is not a projected metric CRS"
    ):
        verify_plan(ring_plan)
    _rewrite(ring_plan, "summary.json", lambda d: {**original, "work_crs": "EPSG:4326"})
    with pytest.raises(InputError, match=r"work_crs = 'EPSG:4326' is not a projected metric CRS"):
        verify_plan(ring_plan)


def test_cone_claimed_against_a_sphere_config_and_cone_without_vehicle(ring_plan, tmp_path):
    def conify(doc):
        for f in doc["features"]:
            if f["properties"]["kind"] == "station":
                f["properties"]["sensor_shape"] = "cone"
        return doc

    _rewrite(ring_plan, "plan.geojson", conify)
    result = verify_plan(ring_plan)
    assert not result.closed and result.status == "mismatch"
    assert "station of auv 1 claims sensor_shape = 'cone' but the config gives 'sphere'" in result.message
    tif, _, area, line = bay_scenario(tmp_path)
    folder = write_plan(tmp_path / "cones", tif, _bay_cones(), area, cage_line=line)

    def no_vehicle(doc):
        for f in doc["features"]:
            f["properties"].pop("vehicle", None)
        return doc

    _rewrite(folder, "plan.geojson", no_vehicle)
    with pytest.raises(InputError, match=r"station of auv 1 has a cone sensor but no vehicle position"):
        verify_plan(folder)


def test_contaminated_area_on_land(tmp_path):
    depth = np.full((60, 60), 20.0)
    depth[:20, :20] = 0.0
    tif = write_tif(tmp_path / "land.tif", depth)
    stations = [sphere_station(*xy(1500.0, 1500.0), 10.0, 150.0, 1)]
    area = [xy(100, 100), xy(400, 100), xy(400, 400), xy(100, 400)]
    with pytest.raises(InputError, match=r"sighting .* lies on land of land\.tif"):
        verify_plan(write_plan(tmp_path / "plan", tif, stations, area))


def test_voxel_size_beyond_the_budget(ring_plan):
    with pytest.raises(InputError, match=r"voxel_size_m = 1.0 needs .* voxels \(limit 1,000\)"):
        verify_plan(ring_plan, voxel_size_m=1.0, max_voxels=1000)


# ---------------------------------------------------------------- CLI and JSON


def test_cli_exit_codes_and_json(ring_plan, tmp_path):
    from click.testing import CliRunner

    from geocage.cli import cli

    runner = CliRunner()
    ok = runner.invoke(cli, ["verify", str(ring_plan)])
    assert ok.exit_code == 0, ok.output
    assert ok.stdout.startswith("closed:")
    as_json = runner.invoke(cli, ["verify", str(ring_plan), "--json"])
    assert as_json.exit_code == 0
    doc = json.loads(as_json.stdout)
    assert doc["closed"] is True and doc["status"] == "closed" and doc["station_count"] == 22

    def drop_one(d):
        d["features"] = [f for f in d["features"] if f["properties"].get("auv_id") != 3]
        return d

    _rewrite(ring_plan, "plan.geojson", drop_one)
    leak = runner.invoke(cli, ["verify", str(ring_plan), "--json"])
    assert leak.exit_code == 1
    doc = json.loads(leak.stdout)
    assert doc["closed"] is False and doc["leak_kind"] == "hole" and doc["exit_kind"] == "map edge"
    bad = runner.invoke(cli, ["verify", str(tmp_path / "nowhere")])
    assert bad.exit_code == 2
    assert "does not exist" in bad.output


def test_result_to_dict_is_json_ready(ring_plan):
    result = verify_plan(ring_plan)
    doc = result.to_dict()
    assert json.loads(json.dumps(doc)) == doc
    assert set(doc) >= {"closed", "message", "leak_lon", "leak_lat", "leak_depth_m", "checked_voxels"}
    assert set(doc) >= {"voxel_size_m", "station_count"}


# ---------------------------------------------------------------- property


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(count=st.integers(min_value=12, max_value=30), station_depth_m=st.floats(2.0, 18.0))
def test_closed_only_if_the_balls_really_overlap(tmp_path, count, station_depth_m):
    """Soundness on rings: "closed" implies every pair of neighbouring balls seals surface to seabed.

    Two balls of radius r whose centres are c apart meet in a circle of radius
    sqrt(r^2 - c^2/4) around their midpoint; the ring is closed from surface
    (0 m) to seabed (20 m) only if that radius reaches both.
    """
    base = tmp_path / f"{count}-{station_depth_m:.3f}"
    base.mkdir(exist_ok=True)
    tif, stations, area, line, _ = ring_scenario(base, count=count)
    stations = [dict(s, xyz=(*s["xyz"][:2], station_depth_m)) for s in stations]
    folder = write_plan(base / "plan", tif, stations, area, cage_line=line)
    result = verify_plan(folder, max_voxels=3_000_000)
    chord = 2 * 700.0 * math.sin(math.pi / count)
    reach = max(station_depth_m, 20.0 - station_depth_m)
    sealed = chord < 300.0 and 150.0**2 - chord**2 / 4 >= reach**2
    if result.closed:
        assert sealed
    thickness = 2 * math.sqrt(max(150.0**2 - chord**2 / 4 - reach**2, 0.0))
    if thickness > 100.0:  # four voxels of 25 m: must be proved closed
        assert result.closed, result.message
    if not sealed:
        assert result.status in ("leak", "unresolved")


# ---------------------------------------------------------------- real regions


ROOT = Path(__file__).resolve().parents[1]
REAL_SCENARIOS = ("kattegat", "firth_of_lorn", "medes", "sandy_strait")
_REAL_PLANS: dict[str, Path] = {}


def real_plan(name: str, base: Path) -> Path:
    """Plan pipelines/<name>.toml with the project's planner and write its files (once a session)."""
    from conftest import region_paths

    from geocage.errors import GeocageError

    region_paths(name)
    if name not in _REAL_PLANS:
        planner = pytest.importorskip("geocage.plan.planner")
        outputs = pytest.importorskip("geocage.report.outputs")
        from geocage.config import load_config

        cfg = load_config(ROOT / "pipelines" / f"{name}.toml")
        try:
            result = planner.plan_scenario(cfg)
        except GeocageError as exc:
            pytest.skip(f"the planner cannot plan {name}: {exc}")
        out = base / name
        outputs.write_plan_files(result.plan, result.terrain, out, figures=result.figures)
        _REAL_PLANS[name] = out
    return _REAL_PLANS[name]


def _stations_of(folder: Path) -> tuple[dict, list[dict]]:
    doc = json.loads((folder / "plan.geojson").read_text())
    cage = json.loads((folder / "summary.json").read_text())["cage_type"]
    stations = [
        f
        for f in doc["features"]
        if f["properties"]["kind"] == "station" and f["properties"].get("cage_type", cage) == cage
    ]
    return doc, stations


@pytest.mark.slow
@pytest.mark.parametrize("name", REAL_SCENARIOS)
def test_real_plan_verifies_consistently_with_its_summary(name, tmp_path_factory):
    folder = real_plan(name, tmp_path_factory.getbasetemp())
    summary = json.loads((folder / "summary.json").read_text())
    _, stations = _stations_of(folder)
    result = verify_plan(folder)
    assert result.station_count == len(stations)
    assert result.cage_type == summary["cage_type"]
    assert result.checked_voxels > 0
    if summary.get("reachable"):
        # The planner says the cage closes before the entity can reach it: no real leak.
        assert result.status != "leak", result.message


@pytest.mark.slow
@pytest.mark.parametrize("name", REAL_SCENARIOS)
def test_real_plan_without_one_station_leaks_there(name, tmp_path_factory):
    folder = real_plan(name, tmp_path_factory.getbasetemp())
    doc, stations = _stations_of(folder)
    to_work = Transformer.from_crs(
        4326, json.loads((folder / "summary.json").read_text())["work_crs"], always_xy=True
    )
    # the two stations over the deepest water: a capturing cylinder also keeps stations over
    # shoals a metre deep, where the voxels (a layer is tens of metres) see no water to leak through
    deepest = sorted(stations, key=lambda f: -f["properties"]["depth_m"])[:2]
    for gone in deepest:
        out = tmp_path_factory.mktemp(f"{name}-minus")
        for item in folder.iterdir():
            if item.is_file():
                (out / item.name).write_bytes(item.read_bytes())
        kept = [f for f in doc["features"] if f is not gone]
        (out / "plan.geojson").write_text(json.dumps(dict(doc, features=kept)))
        result = verify_plan(out)
        assert not result.closed, result.message
        assert result.status == "leak" and result.leak_kind == "hole", result.message
        gx, gy = to_work.transform(*gone["geometry"]["coordinates"][:2])
        lx, ly = to_work.transform(result.leak_lon, result.leak_lat)
        assert math.hypot(lx - gx, ly - gy) < 2 * gone["properties"]["sensor_range_m"], result.message


def _shift_stations(folder: Path, out: Path, shifts_m: dict[int, np.ndarray]) -> None:
    """Copy a plan folder, moving station features (and a cone's vehicle) by 3-D shifts in metres."""
    summary = json.loads((folder / "summary.json").read_text())
    to_work = Transformer.from_crs(4326, summary["work_crs"], always_xy=True)
    to_lonlat = Transformer.from_crs(summary["work_crs"], 4326, always_xy=True)

    def shifted(coords: list[float], d: np.ndarray) -> list[float]:
        x, y = to_work.transform(*coords[:2])
        lon, lat = to_lonlat.transform(x + d[0], y + d[1])
        return [lon, lat, coords[2] - d[2]]

    for item in folder.iterdir():
        if item.is_file():
            (out / item.name).write_bytes(item.read_bytes())
    doc, stations = _stations_of(folder)
    transits = [f for f in doc["features"] if f["properties"]["kind"] == "transit"]
    for k, d in shifts_m.items():
        f = stations[k]
        hold = f["properties"].get("vehicle", f["geometry"]["coordinates"])
        # the vehicle's transit ends where it holds: move that end too (its length and ETA stay
        # within verify's slack for a few metres; a long move is a claim verify rejects)
        for t in transits:
            end = t["geometry"]["coordinates"][-1]
            if t["properties"]["auv_id"] == f["properties"]["auv_id"] and np.allclose(end, hold, atol=1e-6):
                t["geometry"]["coordinates"][-1] = shifted(end, d)
        f["geometry"]["coordinates"] = shifted(f["geometry"]["coordinates"], d)
        f["properties"]["depth_m"] = -f["geometry"]["coordinates"][2]
        if "vehicle" in f["properties"]:
            f["properties"]["vehicle"] = shifted(f["properties"]["vehicle"], d)
    (out / "plan.geojson").write_text(json.dumps(doc))


def _with_config_edit(folder: Path, out: Path, edit) -> Path:
    """Point a copied plan at an edited copy of its config (checksum updated: a consistent plan file set)."""
    import hashlib

    summary = json.loads((out / "summary.json").read_text())
    config = Path(summary["inputs"]["config"]["path"])
    text = edit(config.read_text()).replace('"../../', f'"{config.parent}/../../')
    copy = out.parent / f"{out.name}.toml"
    copy.write_text(text)
    summary["inputs"]["config"] = {"path": str(copy), "sha256": hashlib.sha256(copy.read_bytes()).hexdigest()}
    (out / "summary.json").write_text(json.dumps(summary))
    return out


@pytest.mark.slow
@pytest.mark.parametrize("name", REAL_SCENARIOS)
def test_real_plan_sensors_shrink_with_station_keeping_and_a_moved_station_opens_it(name, tmp_path_factory):
    """verify senses only what a vehicle drifting by the config's station keeping still senses: with
    the keeping raised to 60 % of the range (a cone's to 20 %) the cage opens; one station moved well
    beyond its wall patch opens it too."""
    folder = real_plan(name, tmp_path_factory.getbasetemp())
    summary = json.loads((folder / "summary.json").read_text())
    cage = summary["cage_type"]
    wall = cage == "containing" or summary["capture"].get("shape") == "cylinder"
    if not (wall and summary.get("reachable")):
        pytest.skip(f"{name}: no reachable wall (containing cage or capturing cylinder)")
    _, stations = _stations_of(folder)
    k = int(np.argmax([f["properties"]["depth_m"] for f in stations]))  # over deep water (see above)
    away = 2.5 * stations[k]["properties"]["sensor_range_m"]
    out = tmp_path_factory.mktemp(f"{name}-moved")
    _shift_stations(folder, out, {k: np.array([away, 0.0, 0.0])})
    result = verify_plan(out)
    assert not result.closed
    phase = next(p for p in result.phases if p["cage_type"] == cage)
    assert phase["status"] in ("leak", "unresolved", "late"), result.message  # late: its transit grew
    out = tmp_path_factory.mktemp(f"{name}-keeping")
    for item in folder.iterdir():
        if item.is_file():
            (out / item.name).write_bytes(item.read_bytes())
    # a cone loses keeping * (1 + 1 / sin(half-angle)) of its height: a fifth of the range is plenty
    keeping = (0.2 if summary["sensor_shape"] == "cone" else 0.6) * summary["sensor_range_m"]
    _with_config_edit(
        folder, out, lambda t: t.replace("[sensor]", f"[sensor]\nstation_keeping_m = {keeping}")
    )
    result = verify_plan(out)
    assert not result.closed
    assert (
        f"station_keeping_m = {summary['station_keeping_m']!r} but the config gives {keeping!r}"
        in result.message
    )
    phase = next(p for p in result.phases if p["cage_type"] == cage)
    assert phase["status"] in ("leak", "unresolved"), result.message


@pytest.mark.parametrize("name", REAL_SCENARIOS)
def test_real_capture_stations_end_their_shrink_at_the_capture_radius(name, tmp_path_factory):
    """A capturing cylinder's stations move straight towards the axis, holding their depth, to the
    capture radius: plan.geojson says where (``capture_position``), and each mission flies there."""
    folder = real_plan(name, tmp_path_factory.getbasetemp())
    summary = json.loads((folder / "summary.json").read_text())
    capture = summary.get("capture") or {}
    if summary["cage_type"] != "capturing" or capture.get("shape") != "cylinder":
        pytest.skip(f"{name}: no capturing cylinder")
    to_work = Transformer.from_crs(4326, summary["work_crs"], always_xy=True)
    doc, stations = _stations_of(folder)
    sighting = [f for f in doc["features"] if f["properties"]["kind"] == "sighting"][-1]
    cx, cy = to_work.transform(*sighting["geometry"]["coordinates"][:2])
    for f in stations:
        (sx, sy), (ex, ey) = (
            to_work.transform(*c[:2])
            for c in (f["geometry"]["coordinates"], f["properties"]["capture_position"])
        )
        assert math.hypot(sx - cx, sy - cy) == pytest.approx(capture["radius_m"], rel=1e-3)
        assert math.hypot(ex - cx, ey - cy) == pytest.approx(capture["capture_radius_m"], rel=1e-3)
        assert f["properties"]["capture_position"][2] == pytest.approx(
            f["geometry"]["coordinates"][2], abs=0.01
        )
        mission = json.loads(  # the capture's mission set (phase folder of a two-phase plan)
            (
                folder / f["properties"]["mission_folder"] / f"mission-auv{f['properties']['auv_id']}.plan"
            ).read_text()
        )
        lat, lon = mission["mission"]["items"][-1]["params"][4:6]
        assert math.hypot(*np.subtract(to_work.transform(lon, lat), (ex, ey))) < 0.5


def test_a_refinement_may_use_a_quarter_of_the_memory_but_an_explicit_limit_holds(monkeypatch):
    """Unresolved phases refine past the first window's 25 M voxels on a machine with the memory."""
    import os

    from geocage.verify.phase import DEFAULT_MAX_VOXELS, refine_max_voxels

    pages = {"SC_PAGE_SIZE": 4096, "SC_PHYS_PAGES": 16 * 2**30 // 4096}  # 16 GiB
    monkeypatch.setattr(os, "sysconf", lambda name: pages[name])
    assert refine_max_voxels() == int(0.25 * 16 * 2**30 / 40)  # about 107 M voxels
    assert refine_max_voxels(500_000_000) == 500_000_000  # never below the window's own limit
    pages["SC_PHYS_PAGES"] = 2 * 2**30 // 4096  # 2 GiB: the default window stays the limit
    assert refine_max_voxels() == DEFAULT_MAX_VOXELS
