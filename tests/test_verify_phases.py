"""verify checks every phase, recomputed from the inputs (issues #15 and #19).

Real two-phase plans (Kattegat, Firth of Lorn: a containing cage, then a
capturing cylinder) lose one station of each phase, all containing stations,
or have their claims tampered with; synthetic plans built by hand check the
timing (a vehicle that arrives late) and a lon/lat raster whose one-cell
channel verify must see at the source's own resolution.
"""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest
from pyproj import Transformer
from test_verify import (
    CRS_EPSG,
    FLEET_M_S,
    _feature,
    _ring_coords,
    lonlat,
    real_plan,
    ring_scenario,
    sha256_file,
    sphere_station,
    write_plan,
)

from geocage.errors import InputError
from geocage.verify import verify_plan

TWO_PHASE = ("kattegat", "firth_of_lorn")


def _copy(folder: Path, out: Path) -> Path:
    out.mkdir(parents=True, exist_ok=True)
    for item in folder.iterdir():
        if item.is_file():
            shutil.copy(item, out / item.name)
    return out


def _edit(folder: Path, name: str, edit) -> None:
    path = folder / name
    path.write_text(json.dumps(edit(json.loads(path.read_text()))))


def _stations(doc: dict, cage: str) -> list[dict]:
    return [
        f
        for f in doc["features"]
        if f["properties"]["kind"] == "station" and f["properties"]["cage_type"] == cage
    ]


def _phase(result, cage: str) -> dict:
    return next(p for p in result.phases if p["cage_type"] == cage)


@pytest.mark.slow
@pytest.mark.parametrize("name", TWO_PHASE)
def test_two_phase_plan_verifies_each_phase_closed(name, tmp_path_factory):
    folder = real_plan(name, tmp_path_factory.getbasetemp())
    result = verify_plan(folder)
    assert result.closed, result.message
    # the capturing cylinder is checked where it closes and where its shrink ends
    assert [p["cage_type"] for p in result.phases] == ["containing", "capturing", "shrunk capturing"]
    assert all(p["status"] == "closed" for p in result.phases)
    assert len(result.message.splitlines()) == 3  # one line per phase


@pytest.mark.slow
@pytest.mark.parametrize("name", TWO_PHASE)
@pytest.mark.parametrize("cage", ["containing", "capturing"])
def test_dropping_one_station_of_either_phase_leaks_near_it(name, cage, tmp_path_factory):
    folder = real_plan(name, tmp_path_factory.getbasetemp())
    doc = json.loads((folder / "plan.geojson").read_text())
    work = json.loads((folder / "summary.json").read_text())["work_crs"]
    to_work = Transformer.from_crs(4326, work, always_xy=True)
    # over the deepest water: a station over a metre-deep shoal leaves no water the voxels see
    gone = max(_stations(doc, cage), key=lambda f: f["properties"]["depth_m"])
    out = _copy(folder, tmp_path_factory.mktemp(f"{name}-{cage}-minus"))
    _edit(out, "plan.geojson", lambda d: dict(d, features=[f for f in d["features"] if f != gone]))
    result = verify_plan(out)
    assert not result.closed
    phase = _phase(result, cage)
    assert phase["status"] in ("leak", "unresolved"), result.message
    assert result.leak_lon is not None, result.message
    gx, gy = to_work.transform(*gone["geometry"]["coordinates"][:2])
    lx, ly = to_work.transform(result.leak_lon, result.leak_lat)
    assert math.hypot(lx - gx, ly - gy) < 2 * gone["properties"]["sensor_range_m"], result.message


@pytest.mark.slow
@pytest.mark.parametrize("name", TWO_PHASE)
def test_deleting_every_containing_station_is_not_closed(name, tmp_path_factory):
    folder = real_plan(name, tmp_path_factory.getbasetemp())
    out = _copy(folder, tmp_path_factory.mktemp(f"{name}-no-containing"))

    def drop(d):
        keep = [f for f in d["features"] if f["properties"].get("cage_type") != "containing"]
        return dict(d, features=keep)

    _edit(out, "plan.geojson", drop)
    result = verify_plan(out)
    assert not result.closed
    assert _phase(result, "containing")["status"] == "missing"
    assert result.message.startswith("NOT CHECKED: the containing cage")


@pytest.mark.slow
@pytest.mark.parametrize("name", TWO_PHASE)
def test_a_shrink_that_ends_with_its_stations_apart_is_not_closed(name, tmp_path_factory):
    """Every capture_position pushed out to three times its distance from the sighting: where the
    'shrink' ends the four sensors no longer touch (and it takes longer than summary.json says)."""
    folder = real_plan(name, tmp_path_factory.getbasetemp())
    out = _copy(folder, tmp_path_factory.mktemp(f"{name}-shrink"))
    work = json.loads((folder / "summary.json").read_text())["work_crs"]
    to_work = Transformer.from_crs(4326, work, always_xy=True)
    to_ll = Transformer.from_crs(work, 4326, always_xy=True)

    def push(d):
        sighting = max(
            (f for f in d["features"] if f["properties"]["kind"] == "sighting"),
            key=lambda f: f["properties"]["index"],
        )
        cx, cy = to_work.transform(*sighting["geometry"]["coordinates"][:2])
        for f in _stations(d, "capturing"):
            lon, lat, z = f["properties"]["capture_position"]
            x, y = to_work.transform(lon, lat)
            f["properties"]["capture_position"] = [
                *to_ll.transform(cx + 3.0 * (x - cx), cy + 3.0 * (y - cy)),
                z,
            ]
        return d

    _edit(out, "plan.geojson", push)
    result = verify_plan(out)
    assert not result.closed
    assert _phase(result, "capturing")["status"] == "closed"
    assert _phase(result, "shrunk capturing")["status"] in ("leak", "late", "unresolved"), result.message
    assert "time_to_capture_s" in result.message  # the shrink is longer than summary.json says


@pytest.mark.slow
def test_self_claim_tampers_are_not_closed(tmp_path_factory):
    """#15 item 2 on the Firth of Lorn plan: each tamper alone turns the plan not closed."""
    folder = real_plan("firth_of_lorn", tmp_path_factory.getbasetemp())
    base = tmp_path_factory.mktemp("lorn-tamper")

    # one capturing station gone, the others' sensor_range_m x 1.7
    out = _copy(folder, base / "range")

    def grow(d):
        caps = _stations(d, "capturing")
        feats = [f for f in d["features"] if f is not caps[0]]
        for f in caps[1:]:
            f["properties"]["sensor_range_m"] *= 1.7
        return dict(d, features=feats)

    _edit(out, "plan.geojson", grow)
    result = verify_plan(out)
    assert not result.closed
    assert "claims sensor_range_m" in result.message and "but the config gives 300" in result.message
    assert _phase(result, "capturing")["status"] != "closed", result.message

    # the containing cage's contaminated area moved 3 km east
    out = _copy(folder, base / "area")
    work = json.loads((folder / "summary.json").read_text())["work_crs"]
    to_work = Transformer.from_crs(4326, work, always_xy=True)
    to_ll = Transformer.from_crs(work, 4326, always_xy=True)

    def move(d):
        areas = sorted(
            (f for f in d["features"] if f["properties"]["kind"] == "contaminated_area"),
            key=lambda f: f["properties"]["at_time"],
        )
        ring = areas[0]["geometry"]["coordinates"]

        def shift(p):
            x, y = to_work.transform(p[0], p[1])
            return list(to_ll.transform(x + 3000.0, y))

        areas[0]["geometry"]["coordinates"] = [[shift(p) for p in r] for r in ring]
        return d

    _edit(out, "plan.geojson", move)
    result = verify_plan(out)
    assert not result.closed
    assert "contaminated_area of the containing cage in plan.geojson does not hold" in result.message

    # terrain options edited in summary.json
    out = _copy(folder, base / "options")
    _edit(out, "summary.json", lambda s: {**s, "terrain_options": {**s["terrain_options"], "nodata": "land"}})
    result = verify_plan(out)
    assert not result.closed and result.status == "mismatch"
    assert "terrain_options.nodata = 'land' but the config gives 'coastline'" in result.message

    # the config edited after planning: its checksum no longer matches
    out = _copy(folder, base / "config")
    summary = json.loads((out / "summary.json").read_text())
    config = base / "edited.toml"
    config.write_text(
        Path(summary["inputs"]["config"]["path"]).read_text().replace("range_m = 300.0", "range_m = 600.0")
    )
    bathy = Path(summary["inputs"]["bathymetry"]["path"])
    text = config.read_text()
    for key in ("bathymetry", "coastline"):  # keep the terrain paths resolvable from the copy
        rel = next(line for line in text.splitlines() if line.startswith(key))
        text = text.replace(
            rel, f'{key} = "{Path(summary["inputs"][key]["path"]) if key == "coastline" else bathy}"'
        )
    config.write_text(text)
    summary["inputs"]["config"]["path"] = str(config)
    (out / "summary.json").write_text(json.dumps(summary))
    with pytest.raises(
        InputError, match=r"config file .*edited\.toml has changed since the plan was written"
    ):
        verify_plan(out)
    summary["inputs"]["config"]["sha256"] = sha256_file(config)  # a consistent lie: claims disagree
    (out / "summary.json").write_text(json.dumps(summary))
    result = verify_plan(out)
    assert not result.closed
    assert "claims sensor_range_m = 300" in result.message and "the config gives 600" in result.message


@pytest.mark.slow
def test_medes_plan_flown_by_a_slower_fleet_closes_too_late(tmp_path_factory):
    """The Medes plan (fleet 2 m/s, a 3 s margin) checked against its config with the fleet at 0.5 m/s:
    the recomputed ETAs are four times as long and five vehicles hold after the entity can be there."""
    folder = real_plan("medes", tmp_path_factory.getbasetemp())
    out = _copy(folder, tmp_path_factory.mktemp("medes-slow"))
    summary = json.loads((out / "summary.json").read_text())
    text = Path(summary["inputs"]["config"]["path"]).read_text()
    base = Path(summary["inputs"]["config"]["path"]).parent
    text = text.replace("speed_m_s = 2.0", "speed_m_s = 0.5").replace('"../../', f'"{base}/../../')
    config = out.parent / "medes-slow.toml"
    config.write_text(text)
    summary["inputs"]["config"] = {"path": str(config), "sha256": sha256_file(config)}
    (out / "summary.json").write_text(json.dumps(summary))
    result = verify_plan(out)
    assert not result.closed
    assert result.status == "late", result.message
    assert result.message.startswith("LATE: the containing cage of ")
    late = _phase(result, "containing")["late"]
    assert len(late) >= 3 and all(s > 0 for _, s in late), late
    assert (
        "claims eta_s" in result.message
        and "fleet_speed_m_s = 2.0 but the config gives 0.5" in result.message
    )


# ---------------------------------------------------------------- synthetic timing


def test_a_vehicle_that_arrives_late_fails_with_its_station_and_seconds(tmp_path):
    """Ring of 22 stations 700 m out; the entity swims 1 m/s. Vehicle 6 starts 2 km away: it
    holds at 1000 s, some 300 s after the entity can be at its part of the wall."""
    tif, stations, area, line, sighting = ring_scenario(tmp_path)
    on_time = write_plan(
        tmp_path / "ok", tif, stations, area, cage_line=line, sighting_xyz=sighting, entity_m_s=1.0
    )
    assert verify_plan(on_time).closed
    folder = write_plan(
        tmp_path / "late", tif, stations, area, cage_line=line, sighting_xyz=sighting, entity_m_s=1.0
    )
    doc = json.loads((folder / "plan.geojson").read_text())
    hold = stations[5]["xyz"]
    cx, cy, _ = sighting
    ux, uy = (hold[0] - cx) / 700.0, (hold[1] - cy) / 700.0
    start = (hold[0] + 2000.0 * ux, hold[1] + 2000.0 * uy, 0.0)
    length = math.dist(start, hold)
    eta = length / FLEET_M_S
    for f in doc["features"]:
        p = f["properties"]
        if p.get("auv_id") == 6 and p["kind"] == "transit":
            f["geometry"]["coordinates"][0] = [*lonlat(start[0], start[1]), 0.0]
            p.update(length_m=length, eta_s=eta)
        if p.get("auv_id") == 6 and p["kind"] == "station":
            p["eta_s"] = eta
    (folder / "plan.geojson").write_text(json.dumps(doc))
    config = Path(json.loads((folder / "summary.json").read_text())["inputs"]["config"]["path"])
    lon, lat = lonlat(start[0], start[1])
    text = config.read_text().splitlines()
    starts = [i for i, t in enumerate(text) if t.startswith("  { lon") and "time" not in t]
    text[starts[5]] = f"  {{ lon = {float(lon)!r}, lat = {float(lat)!r}, depth_m = 0.0 }},"
    config.write_text("\n".join(text) + "\n")
    _edit(
        folder,
        "summary.json",
        lambda s: {
            **s,
            "inputs": {**s["inputs"], "config": {"path": str(config), "sha256": sha256_file(config)}},
        },
    )
    result = verify_plan(folder)
    assert not result.closed and result.status == "late", result.message
    phase = _phase(result, "containing")
    (auv, late_s), *_ = sorted(phase["late"], key=lambda item: -item[1])
    assert auv == 6
    assert 280.0 < late_s < 320.0, result.message
    assert "the vehicle of auv 6 arrives" in result.message


def test_a_transit_through_land_or_from_elsewhere_is_a_mismatch(tmp_path):
    depth = np.full((60, 60), 20.0)
    depth[20:40, 5:8] = 0.0  # a strip of land west of the ring
    from test_verify import write_tif

    tif = write_tif(tmp_path / "strip.tif", depth)
    _, stations, area, line, sighting = ring_scenario(tmp_path)
    folder = write_plan(tmp_path / "plan", tif, stations, area, cage_line=line, sighting_xyz=sighting)
    assert verify_plan(folder).closed
    doc = json.loads((folder / "plan.geojson").read_text())
    west = min(stations, key=lambda s: s["xyz"][0])
    for f in doc["features"]:
        p = f["properties"]
        if p["kind"] == "transit" and p["auv_id"] == west["auv_id"]:
            start, end = f["geometry"]["coordinates"]
            f["geometry"]["coordinates"] = [
                start,
                [*lonlat(500_000.0 + 100.0, 6_200_000.0 - 1500.0), -5.0],
                start,
                end,
            ]
    (folder / "plan.geojson").write_text(json.dumps(doc))
    result = verify_plan(folder)
    assert not result.closed and result.status == "mismatch"
    assert (
        f"the transit of auv {west['auv_id']} to its containing station crosses land of strip.tif"
        in result.message
    )
    assert "claims eta_s" in result.message  # and the detour makes its ETA a false claim


# ---------------------------------------------------------------- a lon/lat source


LON0, LAT0 = 9.0, 55.94  # near the grid origin of test_verify (EPSG:32632 central meridian)
DLON, DLAT = 0.0008, 0.00045  # about 50 m x 50 m cells at 56 N


def _lonlat_tif(path: Path, depth: np.ndarray) -> Path:
    import rasterio
    from affine import Affine

    with rasterio.open(
        path, "w", driver="GTiff", width=depth.shape[1], height=depth.shape[0], count=1, dtype="float32",
        crs="EPSG:4326", transform=Affine(DLON, 0, LON0, 0, -DLAT, LAT0), nodata=np.nan,
    ) as ds:  # fmt: skip
        ds.write(depth.astype("float32"), 1)
    return path


def test_lonlat_source_one_cell_channel_is_seen_by_verify(tmp_path):
    """A bay of a lon/lat raster closed at its mouth by a wall of stations; a one-cell channel
    through its west shore to the map edge. The plan relies on the shore being land: verify, on the
    source raster at its own resolution, finds the channel; filled in, the same plan is closed."""
    depth = np.full((60, 80), 20.0)
    depth[:10, :] = 0.0
    depth[50:, :] = 0.0
    depth[:, :10] = 0.0
    to_work = Transformer.from_crs(4326, CRS_EPSG, always_xy=True)

    def work(col: float, row: float) -> tuple[float, float]:
        x, y = to_work.transform(LON0 + col * DLON, LAT0 - row * DLAT)
        return float(x), float(y)

    north, south = work(40, 10), work(40, 50)
    gap = math.dist(north, south)
    count = math.ceil(gap / 200.0)
    stations = []
    for k in range(count):
        t = (k + 0.5) / count
        x, y = north[0] + t * (south[0] - north[0]), north[1] + t * (south[1] - north[1])
        stations.append(sphere_station(x, y, 10.0, 150.0, k + 1))
    area = [work(15, 15), work(35, 15), work(35, 45), work(15, 45)]
    line = [north, south]
    closed_tif = _lonlat_tif(tmp_path / "closed.tif", depth)
    plan = write_plan(tmp_path / "closed", closed_tif, stations, area, cage_line=line)
    result = verify_plan(plan)
    assert result.closed, result.message
    depth[30, :10] = 20.0  # one cell (about 50 m) wide, 10 cells long, out to the west edge
    open_tif = _lonlat_tif(tmp_path / "channel.tif", depth)
    plan = write_plan(tmp_path / "channel", open_tif, stations, area, cage_line=line)
    result = verify_plan(plan)
    assert not result.closed and result.status == "leak", result.message
    assert result.exit_kind == "map edge" and result.leak_kind == "around"
    assert abs(result.exit_lat - (LAT0 - 30.5 * DLAT)) < DLAT
    assert result.exit_lon < LON0 + DLON


def test_the_plans_feature_collection_is_checked_per_phase_in_one_line_each(tmp_path):
    """A synthetic containing ring plus a capturing ring inside it: two lines, both closed."""
    tif, stations, area, line, sighting = ring_scenario(tmp_path)
    cx, cy, _ = sighting
    inner = [
        sphere_station(cx + 300 * math.cos(a), cy + 300 * math.sin(a), 10.0, 150.0, 30 + k, cage="capturing")
        for k, a in enumerate(np.arange(10) * 2 * math.pi / 10)
    ]
    small = [(cx + 150 * math.cos(a), cy + 150 * math.sin(a)) for a in np.linspace(0, 2 * math.pi, 24)[:-1]]
    folder = write_plan(
        tmp_path / "two", tif, [*stations, *inner], area, cage_line=line, sighting_xyz=sighting
    )
    doc = json.loads((folder / "plan.geojson").read_text())
    ring = [*small, small[0]]
    inner_line = [(cx + 300 * math.cos(a), cy + 300 * math.sin(a)) for a in np.linspace(0, 2 * math.pi, 41)]
    doc["features"] += [
        _feature(
            {"type": "Polygon", "coordinates": [_ring_coords(ring)]},
            kind="contaminated_area",
            cage_type="capturing",
        ),
        _feature(
            {"type": "LineString", "coordinates": _ring_coords(inner_line)},
            kind="cage",
            cage_type="capturing",
        ),
    ]
    for f in doc["features"]:
        if f["properties"]["kind"] == "contaminated_area" and "cage_type" not in f["properties"]:
            f["properties"]["cage_type"] = "containing"
    (folder / "plan.geojson").write_text(json.dumps(doc))
    _edit(
        folder,
        "summary.json",
        lambda s: {**s, "cage_type": "capturing", "containing": {}, "capture": {"shape": "cylinder"}},
    )
    result = verify_plan(folder)
    assert result.closed, result.message
    assert [p["status"] for p in result.phases] == ["closed", "closed"]
    assert len(result.message.splitlines()) == 2
    # one capturing station gone: the capture leaks, the containing cage still holds
    gone = next(
        f
        for f in doc["features"]
        if f["properties"].get("auv_id") == 33 and f["properties"]["kind"] == "station"
    )
    _edit(folder, "plan.geojson", lambda d: dict(d, features=[f for f in d["features"] if f != gone]))
    result = verify_plan(folder)
    assert not result.closed
    assert result.phases[0]["status"] == "closed"
    assert _phase(result, "capturing")["status"] == "leak", result.message
