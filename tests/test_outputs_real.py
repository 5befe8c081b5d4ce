"""Every validator on the files `geocage plan` writes for the four real regions.

The plans are the ones tests/test_verify.py makes (planned once a session);
here each written file is checked against its schema: GeoJSON with
geojson-pydantic and RFC 7946's ring orientation, KML against the OGC KML 2.2
schema (fastkml), each QGroundControl plan against ../shared/schemas'
ArduSub schema, GPX against the GPX 1.1 XSD.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from shapely.geometry import shape
from test_verify import real_plan

SCHEMAS = Path(__file__).resolve().parents[2] / "shared" / "schemas"
REGIONS = ["kattegat", "firth_of_lorn", "medes", "sandy_strait"]


@pytest.fixture(scope="module")
def plans(tmp_path_factory):
    base = tmp_path_factory.mktemp("real-plans")
    return {name: real_plan(name, base) for name in REGIONS}


@pytest.mark.parametrize("name", REGIONS)
def test_geojson_is_rfc7946(plans, name):
    geojson_pydantic = pytest.importorskip("geojson_pydantic")
    doc = json.loads((plans[name] / "plan.geojson").read_text())
    geojson_pydantic.FeatureCollection.model_validate(doc)
    assert "crs" not in doc
    kinds = {f["properties"]["kind"] for f in doc["features"]}
    assert {"sighting", "contaminated_area", "cage", "station", "transit"} <= kinds
    for f in doc["features"]:
        if f["geometry"] and f["geometry"]["type"] in ("Polygon", "MultiPolygon"):
            polys = list(getattr(shape(f["geometry"]), "geoms", [shape(f["geometry"])]))
            assert all(p.exterior.is_ccw for p in polys)
        if f["properties"]["kind"] == "station":
            lon, lat, z = f["geometry"]["coordinates"]
            assert -180 <= lon <= 180 and -90 <= lat <= 90
            assert z == pytest.approx(-f["properties"]["depth_m"], abs=0.01)


@pytest.mark.parametrize("name", REGIONS)
def test_kml_is_ogc_valid(plans, name):
    from fastkml import validator

    assert validator.validate(file_to_validate=plans[name] / "plan.kml") is True


@pytest.mark.parametrize("name", REGIONS)
def test_qgc_plans_match_the_ardusub_schema(plans, name):
    jsonschema = pytest.importorskip("jsonschema")
    check = jsonschema.Draft202012Validator(
        json.loads((SCHEMAS / "qgc-plan-ardusub.schema.json").read_text())
    )
    missions = sorted(plans[name].rglob("mission-auv*.plan"))
    stations = [
        f
        for f in json.loads((plans[name] / "plan.geojson").read_text())["features"]
        if f["properties"]["kind"] == "station"
    ]
    # one mission per vehicle and phase, in the folder its station names
    wanted = {(f["properties"]["mission_folder"], f["properties"]["auv_id"]) for f in stations}
    assert {(str(p.parent.relative_to(plans[name])), int(p.stem[11:])) for p in missions} == wanted
    assert missions
    speed = json.loads((plans[name] / "summary.json").read_text())["fleet_speed_m_s"]
    for path in missions:
        doc = json.loads(path.read_text())
        assert sorted(check.iter_errors(doc), key=str) == []
        first, *_, last = doc["mission"]["items"]  # the fleet speed first, the hold until released last
        assert (first["command"], first["params"][1]) == (178, pytest.approx(speed, abs=0.005))
        assert last["command"] == 17


@pytest.mark.parametrize("name", REGIONS)
def test_gpx_is_valid_gpx_11(plans, name):
    xmlschema = pytest.importorskip("xmlschema")
    xmlschema.XMLSchema(str(SCHEMAS / "gpx-1.1.xsd")).validate(str(plans[name] / "routes.gpx"))
