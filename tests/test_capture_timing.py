"""A later sighting made before the fleet deploys: the capture leaves at the deployment, never before.

``fleet.deploy_time`` is when the vehicles may leave their starts. A capture
planned at a later sighting that comes before it is flown from the
deployment (the vehicles still at their starts), and every time the plan
writes for it (``fly_from``, ``on_station_by``, ``close_time``, the
contaminated area's ``at_time``) follows from that departure, so that
``geocage verify`` finds what the plan claims.
"""

from __future__ import annotations

import json
from datetime import datetime, timedelta

import pytest

from tests.conftest import run_cli, sample_config_text

DEPLOY = "2026-05-20T12:05:00Z"
EARLY_SIGHTING = (
    '  { lon = -123.45, lat = 49.20, depth_m = 50.0, time = "2026-05-20T12:00:00Z" },\n'
    '  { lon = -123.455, lat = 49.203, depth_m = 60.0, time = "2026-05-20T12:02:00Z" },\n'
)


def _t(text: str) -> datetime:
    return datetime.fromisoformat(text.replace("Z", "+00:00"))


@pytest.fixture(scope="module")
def early_capture(sample_survey, tmp_path_factory):
    """``pipelines/sample.toml`` with a second sighting at 12:02, three minutes before the deployment."""
    raster, coast = sample_survey
    base = tmp_path_factory.mktemp("capture-early")
    text = sample_config_text(raster, coast)
    one = '  { lon = -123.45, lat = 49.20, depth_m = 50.0, time = "2026-05-20T12:00:00Z" },\n'
    assert one in text and f'deploy_time = "{DEPLOY}"' in text
    config = base / "capearly.toml"
    config.write_text(text.replace(one, EARLY_SIGHTING))
    out = base / "out"
    code, stdout, stderr, exc = run_cli("plan", config, "--out", out)
    assert exc is None and code == 0, stderr
    return out, stdout


def test_a_capture_seen_before_the_deployment_leaves_at_the_deployment(early_capture):
    out, stdout = early_capture
    summary = json.loads((out / "summary.json").read_text())
    assert summary["cage_type"] == "capturing" and summary["reachable"]
    sets = {m["cage_type"]: m for m in summary["missions"]}
    deploy = _t(DEPLOY)
    for m in sets.values():
        assert _t(m["fly_from"]) >= deploy, m  # no vehicle leaves before the fleet deploys
    capture = sets["capturing"]
    assert _t(capture["fly_from"]) == deploy
    assert "deployment" in capture["start_at"]
    # it closes when its last vehicle arrives, flying from the deployment
    bottleneck = timedelta(seconds=summary["bottleneck_eta_s"])
    assert _t(capture["on_station_by"]) == pytest.approx(deploy + bottleneck, abs=timedelta(seconds=0.01))
    assert _t(summary["close_time"]) == _t(capture["on_station_by"])
    seen = _t("2026-05-20T12:02:00Z")
    after = summary["capture"]["close_after_sighting_s"]
    assert after == pytest.approx((deploy - seen).total_seconds() + summary["bottleneck_eta_s"], abs=1e-6)
    fc = json.loads((out / "plan.geojson").read_text())
    areas = {
        f["properties"]["cage_type"]: f["properties"]
        for f in fc["features"]
        if f["properties"]["kind"] == "contaminated_area"
    }
    assert _t(areas["capturing"]["at_time"]) == _t(capture["on_station_by"])
    for f in fc["features"]:
        p = f["properties"]
        if p["kind"] in ("station", "transit") and p.get("phase") == capture["phase"]:
            assert _t(p["fly_from"]) == deploy
    assert f"{DEPLOY}" in stdout


def test_verify_finds_the_early_capture_as_planned(early_capture):
    out, _ = early_capture
    code, stdout, stderr, exc = run_cli("verify", out)
    assert exc is None, exc
    report = stdout + stderr
    problems = [ln for ln in report.splitlines() if ln.startswith(("MISMATCH", "LEAK", "LATE"))]
    assert not problems, report
    assert "closed: the capturing cage" in report, report
    # the containing cover may be tight within verify's finest voxel (UNRESOLVED, exit 1): not a leak
    assert code == 0 or "UNRESOLVED: the containing cage" in report, report
