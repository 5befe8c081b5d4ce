"""verify's LATE check comes from its own data, never from the plan's cage lines.

The paper's rule: a cage counts only if it closes (its last vehicle on
station) before the contaminated set reaches it. verify checks it on the wall
points it knows without trusting the plan: the stations (:mod:`geocage.verify.closing`).
The audit's tamper -- a station handed to a vehicle far away, with the
summary's closing time made to agree -- must fail whether the cage line is
intact, moved or deleted; the honest plan must pass whatever its lines say.
Phase statuses are asserted (not only ``closed``) so that other checks'
findings cannot make these tests pass.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
import sys
from datetime import datetime, timedelta
from pathlib import Path

import numpy as np
import pytest
from pyproj import Transformer
from test_verify import FLEET_M_S, lonlat, ring_scenario, sha256_file, write_plan

from geocage.verify import verify_plan
from tests.conftest import sample_config_text

ROOT = Path(__file__).resolve().parents[1]


def _phase(result, cage: str = "containing") -> dict:
    return next(p for p in result.phases if p["cage_type"] == cage)


def _features(folder: Path) -> list[dict]:
    return json.loads((folder / "plan.geojson").read_text())["features"]


def _write_features(folder: Path, feats: list[dict]) -> None:
    (folder / "plan.geojson").write_text(json.dumps({"type": "FeatureCollection", "features": feats}))


def _shift(coords, dlon: float):
    return (
        [_shift(c, dlon) for c in coords] if isinstance(coords[0], list) else [coords[0] + dlon, *coords[1:]]
    )


def _edit_cage_lines(folder: Path, how: str) -> None:
    """Move every ``kind=cage`` line 0.5 degrees east, or delete them."""
    feats = _features(folder)
    if how == "deleted":
        feats = [f for f in feats if f["properties"]["kind"] != "cage"]
    elif how == "moved":
        for f in feats:
            if f["properties"]["kind"] == "cage":
                f["geometry"]["coordinates"] = _shift(f["geometry"]["coordinates"], 0.5)
    _write_features(folder, feats)


def _copy(folder: Path, out: Path) -> Path:
    shutil.copytree(folder, out)
    return out


# ---------------------------------------------------------------- the embedded sample


@pytest.fixture(scope="module")
def sample_plan(sample_survey, tmp_path_factory) -> Path:
    """``geocage plan pipelines/sample.toml`` on the written sample."""
    raster, coast = sample_survey
    base = tmp_path_factory.mktemp("timing-sample")
    text = sample_config_text(raster, coast)
    config = base / "sample.toml"
    config.write_text(text)
    out = base / "plan"
    cmd = [sys.executable, "-m", "geocage", "plan", str(config), "--out", str(out), "-q"]
    proc = subprocess.run(cmd, env=dict(os.environ, PYTHONPATH=str(ROOT)), capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    return out


def _north_station(feats: list[dict]) -> int:
    """The auv of the station nearest the north shore of the sample's cage (the audit's auv 17)."""
    stations = [f for f in feats if f["properties"]["kind"] == "station"]
    best = min(stations, key=lambda f: math.dist(f["geometry"]["coordinates"][:2], (-123.458, 49.226)))
    return best["properties"]["auv_id"]


def _hand_station_to(folder: Path, new: int) -> tuple[int, float]:
    """The audit's tamper: auv ``new`` flies straight from its configured start to the north station.

    The transit, both ETAs and summary.json's close_time are made to agree, so
    only the timing can tell. Returns the station's old auv and the new
    vehicle's arrival (s after the sighting).
    """
    import tomllib

    summary = json.loads((folder / "summary.json").read_text())
    cfg = tomllib.loads(Path(summary["inputs"]["config"]["path"]).read_text())
    tf = Transformer.from_crs(4326, summary["work_crs"], always_xy=True)
    feats = _features(folder)
    old = _north_station(feats)
    assert all(f["properties"].get("auv_id") != new for f in feats), "auv 5 must be free"
    station = next(
        f for f in feats if f["properties"]["kind"] == "station" and f["properties"]["auv_id"] == old
    )
    transit = next(
        f for f in feats if f["properties"]["kind"] == "transit" and f["properties"]["auv_id"] == old
    )
    start = cfg["fleet"]["starts"][new - 1]
    path = [[start["lon"], start["lat"], -start["depth_m"]], list(transit["geometry"]["coordinates"][-1])]
    xyz = np.array([[*tf.transform(p[0], p[1]), -p[2]] for p in path])
    length = float(np.linalg.norm(np.diff(xyz, axis=0), axis=1).sum())
    eta = length / cfg["fleet"]["speed_m_s"]
    transit["geometry"]["coordinates"] = path
    transit["properties"]["length_m"] = length
    for f in (station, transit):
        f["properties"].update(auv_id=new, eta_s=eta)
    _write_features(folder, feats)
    etas = [f["properties"]["eta_s"] for f in feats if f["properties"]["kind"] == "station"]
    deploy = datetime.fromisoformat(cfg["fleet"]["deploy_time"].replace("Z", "+00:00"))
    summary["close_time"] = (deploy + timedelta(seconds=max(etas))).isoformat().replace("+00:00", "Z")
    (folder / "summary.json").write_text(json.dumps(summary))
    sighting = datetime.fromisoformat(cfg["entity"]["sightings"][0]["time"].replace("Z", "+00:00"))
    return old, (deploy - sighting).total_seconds() + eta


@pytest.mark.parametrize("lines", ["intact", "moved", "deleted"])
def test_honest_sample_plan_closes_whatever_its_cage_lines_say(sample_plan, tmp_path, lines):
    folder = _copy(sample_plan, tmp_path / "plan")
    _edit_cage_lines(folder, lines)
    result = verify_plan(folder)
    phase = _phase(result)
    # the timing verdict only: other checks (missions, water depths, voxels) are theirs to judge
    assert phase["late"] == [] and phase["status"] != "late", result.message
    assert result.status != "late" and "LATE" not in result.message, result.message


def test_sample_station_handed_to_a_far_vehicle_is_late_whatever_its_cage_lines_say(sample_plan, tmp_path):
    """auv 5 starts some 22 km from the cage's north station: it holds there long after the entity
    can reach the cage. The verdict, the vehicle and the seconds are the same with the line intact,
    moved 0.5 degrees east or deleted."""
    late = _copy(sample_plan, tmp_path / "late")
    _, arrive_s = _hand_station_to(late, 5)
    verdicts = []
    for how in ("intact", "moved", "deleted"):
        folder = _copy(late, tmp_path / how)
        _edit_cage_lines(folder, how)
        result = verify_plan(folder)
        phase = _phase(result)
        assert not result.closed and result.status == "late", result.message
        assert phase["status"] == "late", result.message
        assert "the vehicle of auv 5 arrives" in result.message
        verdicts.append(phase["late"])
    assert verdicts[0] == verdicts[1] == verdicts[2]
    (auv, late_s), *_ = verdicts[0]
    assert auv == 5
    # the entity (0.6 m/s from the sighting) reaches no station before the straight line lets it
    summary = json.loads((late / "summary.json").read_text())
    tf = Transformer.from_crs(4326, summary["work_crs"], always_xy=True)
    sx, sy = tf.transform(-123.45, 49.20)
    stations = [f for f in _features(late) if f["properties"]["kind"] == "station"]
    nearest_m = min(math.dist((sx, sy), tf.transform(*f["geometry"]["coordinates"][:2])) for f in stations)
    assert 0.0 < late_s <= arrive_s - nearest_m / 0.6 + 1.0, (late_s, arrive_s, nearest_m)
    assert late_s > 500.0  # the honest plan closes with minutes to spare; this one is a quarter hour late


# ---------------------------------------------------------------- synthetic: the threshold


def _ring_with_vehicle_at(tmp_path: Path, name: str, auv: int, arrive_s: float, *, sighting_shift_m=0.0):
    """The ring of 22 stations 700 m round the centre; entity 0.5 m/s from a sighting
    ``sighting_shift_m`` towards station 1; vehicle ``auv`` starts radially outward of its station so
    that it holds at ``arrive_s`` (the others hold after 5 s)."""
    tif, stations, area, line, (cx, cy, cz) = ring_scenario(tmp_path)
    sighting = (cx + sighting_shift_m, cy, cz)
    folder = write_plan(
        tmp_path / name, tif, stations, area, cage_line=line, sighting_xyz=sighting, entity_m_s=0.5
    )
    hold = stations[auv - 1]["xyz"]
    ux, uy = (hold[0] - cx) / 700.0, (hold[1] - cy) / 700.0
    length = arrive_s * FLEET_M_S
    out_m = math.sqrt(length**2 - hold[2] ** 2)
    start = (hold[0] + out_m * ux, hold[1] + out_m * uy, 0.0)
    feats = _features(folder)
    for f in feats:
        p = f["properties"]
        if p.get("auv_id") == auv and p["kind"] == "transit":
            f["geometry"]["coordinates"][0] = [*lonlat(start[0], start[1]), 0.0]
            p.update(length_m=length, eta_s=arrive_s)
        if p.get("auv_id") == auv and p["kind"] == "station":
            p["eta_s"] = arrive_s
    _write_features(folder, feats)
    summary = json.loads((folder / "summary.json").read_text())
    config = Path(summary["inputs"]["config"]["path"])
    text = config.read_text().splitlines()
    starts = [i for i, t in enumerate(text) if t.startswith("  { lon") and "time" not in t]
    lon, lat = lonlat(start[0], start[1])
    text[starts[auv - 1]] = f"  {{ lon = {float(lon)!r}, lat = {float(lat)!r}, depth_m = 0.0 }},"
    config.write_text("\n".join(text) + "\n")
    summary["inputs"]["config"] = {"path": str(config), "sha256": sha256_file(config)}
    (folder / "summary.json").write_text(json.dumps(summary))
    return folder


@pytest.mark.parametrize(("arrive_s", "late_s"), [(1390.0, None), (1410.0, 10.0)])
@pytest.mark.parametrize("lines", ["intact", "deleted"])
def test_a_vehicle_is_late_exactly_when_it_holds_after_the_entity_can_reach_a_station(
    tmp_path, arrive_s, late_s, lines
):
    """Entity at 0.5 m/s from the centre: every station is 700 m away, reachable at 1400 s.
    Vehicle 6 holding at 1390 s is in time, at 1410 s 10 s late; with or without the cage line."""
    folder = _ring_with_vehicle_at(tmp_path, "ring", 6, arrive_s)
    _edit_cage_lines(folder, lines)
    phase = _phase(verify_plan(folder))
    if late_s is None:
        assert phase["status"] == "closed" and phase["late"] == [], phase["message"]
    else:
        assert phase["status"] == "late", phase["message"]
        [(auv, seconds)] = phase["late"]
        assert auv == 6 and abs(seconds - late_s) < 0.5, phase["late"]
        assert "the vehicle of auv 6 arrives 10 s after the entity can reach the cage" in phase["message"]


def test_the_cage_is_late_when_any_vehicle_holds_after_the_entity_can_reach_any_station(tmp_path):
    """The sighting 200 m towards station 1: the entity can be at station 1 (500 m) at 1000 s.
    Vehicle 12, across the ring (900 m away), holds at 1100 s: the cage closes 100 s after the
    contaminated set reaches it, though the entity could reach vehicle 12's own station only at
    1800 s and the flood of the contaminated set at closing (550 m) stays inside the sensors."""
    folder = _ring_with_vehicle_at(tmp_path, "ring", 12, 1100.0, sighting_shift_m=200.0)
    phase = _phase(verify_plan(folder))
    assert phase["status"] == "late", phase["message"]
    [(auv, seconds)] = phase["late"]
    assert auv == 12 and abs(seconds - 100.0) < 0.5, phase["late"]
    in_time = _ring_with_vehicle_at(tmp_path, "ring-ok", 12, 990.0, sighting_shift_m=200.0)
    phase = _phase(verify_plan(in_time))
    assert phase["status"] == "closed" and phase["late"] == [], phase["message"]


def test_a_late_capturing_station_is_judged_in_3d_from_the_later_sighting():
    """A capturing cage's stations are 3-D points of its sphere: a pole station straight above the
    sighting is as far as the others (``closing.point_arrival_s`` with ``in_3d``)."""
    from geocage.verify.closing import point_arrival_s
    from geocage.verify.phase import PhaseSetup

    class _Grid:
        shape = (10, 10)

        @staticmethod
        def work_to_rc(x, y):
            return np.asarray(y) / 100.0, np.asarray(x) / 100.0

    arrival = np.zeros((10, 10))
    setup = PhaseSetup("capturing", (), None, None, (500.0, 500.0, 60.0), arrival, 0.0, 2.0, None)
    xyz = np.array([[500.0, 500.0, 10.0], [550.0, 500.0, 60.0], [5000.0, 500.0, 60.0]])
    got = point_arrival_s(_Grid, setup, xyz, in_3d=True)
    assert np.allclose(got, [25.0, 25.0, 2250.0])
    flat = point_arrival_s(_Grid, setup, xyz, in_3d=False)
    assert np.allclose(flat, [0.0, 25.0, 2250.0])
