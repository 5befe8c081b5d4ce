"""The report in a real browser, offline: headless Chromium through selenium.

Chromium opens ``report.html`` from disk with the network emulated offline
(Chrome DevTools Protocol) and every host name resolving to nothing, so a
file the report still fetched from a CDN would fail. The test collects the
DevTools network events, the browser console and in-page error events, and
asserts that nothing but file:// and data: URLs was requested, that no
request failed and that no script raised; then that every layer is in the
layer control and that clicking a station opens a popup with its depth. A
negative control shows the same harness catches a CDN script and a JS error.

Screenshots go to the test's tmp folder and to out/test-artifacts/.
Skipped only when Chromium is missing and the environment variable CI is
unset; in CI the test must run.
"""

from __future__ import annotations

import dataclasses
import json
import os
import re
import shutil
import time
from pathlib import Path

import pytest
from _plan_fixtures import make_capturing_plan, make_containing_plan, make_fixture_terrain

from geocage.export import plan_feature_collection
from geocage.report import write_report

pytestmark = pytest.mark.browser

CHROMIUM = Path("/usr/bin/chromium")
CHROMEDRIVER = Path("/usr/bin/chromedriver")
ARTIFACTS = Path(__file__).resolve().parents[1] / "out" / "test-artifacts"
IN_CI = bool(os.environ.get("CI"))

if not IN_CI and not (CHROMIUM.exists() and CHROMEDRIVER.exists()):
    pytest.skip(
        "needs /usr/bin/chromium and /usr/bin/chromedriver (apt-get install chromium chromium-driver)",
        allow_module_level=True,
    )
if not IN_CI:
    pytest.importorskip("selenium")

from selenium import webdriver  # noqa: E402
from selenium.webdriver.chrome.service import Service  # noqa: E402
from selenium.webdriver.common.action_chains import ActionChains  # noqa: E402
from selenium.webdriver.common.by import By  # noqa: E402
from selenium.webdriver.support import expected_conditions as ec  # noqa: E402
from selenium.webdriver.support.ui import WebDriverWait  # noqa: E402

ERROR_HOOK = """
window.__geocageErrors = [];
window.addEventListener('error', function (e) {
  var t = e.target;
  var what = (t && t !== window && (t.src || t.href)) ? 'failed to load ' + (t.src || t.href) : e.message;
  window.__geocageErrors.push(String(what));
}, true);
window.addEventListener('unhandledrejection', function (e) {
  window.__geocageErrors.push('unhandled rejection: ' + e.reason);
});
"""

LAYERS = [
    "Bathymetry",
    "Land",
    "Contaminated area",
    "Cage",
    "Transits",
    "Stations",
    "Sightings",
    "Vehicle starts",
]


@pytest.fixture(scope="module")
def driver(tmp_path_factory):
    options = webdriver.ChromeOptions()
    options.binary_location = str(CHROMIUM)
    for flag in (
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-quic",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--disable-default-apps",
        "--disable-extensions",
        "--no-default-browser-check",
        "--disable-domain-reliability",
        "--disable-client-side-phishing-detection",
        "--disable-dev-shm-usage",
        "--host-resolver-rules=MAP * ~NOTFOUND, EXCLUDE localhost",
        "--window-size=1400,900",
        f"--user-data-dir={tmp_path_factory.mktemp('chromium-profile')}",
    ):
        options.add_argument(flag)
    options.set_capability("goog:loggingPrefs", {"performance": "ALL", "browser": "ALL"})
    # an explicit chromedriver: selenium-manager must never download one
    drv = webdriver.Chrome(service=Service(executable_path=str(CHROMEDRIVER)), options=options)
    drv.execute_cdp_cmd("Network.enable", {})
    drv.execute_cdp_cmd(
        "Network.emulateNetworkConditions",
        {"offline": True, "latency": 0, "downloadThroughput": -1, "uploadThroughput": -1},
    )
    drv.execute_cdp_cmd("Page.addScriptToEvaluateOnNewDocument", {"source": ERROR_HOOK})
    yield drv
    drv.quit()


def _open(driver, path: Path) -> None:
    driver.get_log("performance")  # drop events of earlier pages
    driver.get_log("browser")
    driver.get(path.as_uri())
    WebDriverWait(driver, 20).until(lambda d: d.execute_script("return document.readyState") == "complete")


def _problems(driver) -> list[str]:
    """Remote or failed requests, console errors and in-page error events so far."""
    problems = []
    for entry in driver.get_log("performance"):
        message = json.loads(entry["message"])["message"]
        params = message.get("params", {})
        if message["method"] == "Network.requestWillBeSent":
            url = params["request"]["url"]
            if not url.startswith(("file:", "data:", "about:")):
                problems.append(f"request to {url}")
        elif message["method"] == "Network.loadingFailed":
            problems.append(f"failed request {params.get('requestId')}: {params.get('errorText')}")
    problems += [f"console: {e['message']}" for e in driver.get_log("browser") if e["level"] == "SEVERE"]
    problems += [f"page error: {e}" for e in driver.execute_script("return window.__geocageErrors || []")]
    return problems


def _auv_ids(marker) -> list[int]:
    classes = marker.get_attribute("class").split()
    return [int(c.removeprefix("geocage-auv-")) for c in classes if c.startswith("geocage-auv-")]


def _station_lonlat(plan) -> dict[int, tuple[float, float]]:
    fc = plan_feature_collection(plan)
    return {
        f["properties"]["auv_id"]: tuple(f["geometry"]["coordinates"][:2])
        for f in fc["features"]
        if f["properties"]["kind"] == "station"
    }


def _popup_text(driver) -> str:
    """Text of the open popup ('' if none); re-queried, as Leaflet replaces popups."""
    texts = [e.text for e in driver.find_elements(By.CSS_SELECTOR, ".leaflet-popup-content")]
    return " ".join(texts)


def _measure_a_line(driver) -> str:
    wait = WebDriverWait(driver, 10)
    ActionChains(driver).move_to_element(
        driver.find_element(By.CSS_SELECTOR, ".leaflet-control-measure")
    ).perform()
    wait.until(ec.element_to_be_clickable((By.CSS_SELECTOR, ".leaflet-control-measure a.js-start"))).click()
    the_map = driver.find_element(By.CSS_SELECTOR, ".folium-map")
    for dx, dy in ((-200, 0), (100, 60)):
        ActionChains(driver).move_to_element_with_offset(the_map, dx, dy).click().perform()
    wait.until(ec.element_to_be_clickable((By.CSS_SELECTOR, ".leaflet-control-measure a.js-finish"))).click()
    return wait.until(lambda d: "Linear measurement" in _popup_text(d) and _popup_text(d))


def _screenshot(driver, path: Path) -> None:
    metrics = driver.execute_cdp_cmd("Page.getLayoutMetrics", {})
    size = metrics["cssContentSize"]
    shot = driver.execute_cdp_cmd(
        "Page.captureScreenshot",
        {
            "format": "png",
            "captureBeyondViewport": True,
            "clip": {"x": 0, "y": 0, "width": size["width"], "height": size["height"], "scale": 1},
        },
    )
    import base64

    path.write_bytes(base64.b64decode(shot["data"]))
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    shutil.copy(path, ARTIFACTS / path.name)


@pytest.fixture(scope="module")
def terrain():
    return make_fixture_terrain()


@pytest.mark.parametrize("cage_type", ["containing", "capturing"])
def test_report_works_offline_with_layers_and_station_popups(driver, terrain, tmp_path, cage_type):
    plan = make_containing_plan(terrain) if cage_type == "containing" else make_capturing_plan(terrain)
    report = write_report(plan, terrain, tmp_path / "report.html")
    _open(driver, report)
    wait = WebDriverWait(driver, 20)
    wait.until(ec.presence_of_element_located((By.CSS_SELECTOR, ".leaflet-control-layers")))

    names = [
        e.text.strip()
        for e in driver.find_elements(By.CSS_SELECTOR, ".leaflet-control-layers-overlays label")
    ]
    expected = LAYERS + (["Capture sphere"] if cage_type == "capturing" else [])
    assert sorted(n for n in names if n) == sorted(expected)
    assert driver.find_elements(By.CSS_SELECTOR, ".leaflet-control-measure")
    assert driver.find_elements(By.CSS_SELECTOR, ".geocage-legend")
    legend = driver.find_element(By.CSS_SELECTOR, ".geocage-legend").text
    for words in ("cage", "contaminated area", "transit", "station", "vehicle start", "sighting"):
        assert words in legend
    headline = driver.find_element(By.CSS_SELECTOR, ".geocage-top .geocage-headline")
    assert headline.is_displayed() and headline.text.startswith(("Contain", "Capture"))
    assert "6 of 6 available" in driver.find_element(By.CSS_SELECTOR, ".geocage-keyfigures").text
    starts = driver.find_elements(By.CSS_SELECTOR, "path.geocage-start")
    assert len(starts) == len({t.auv_id for t in plan.transits})

    images = driver.execute_script(
        "return Array.from(document.images).map(i => [i.className, i.complete && i.naturalWidth > 0])"
    )
    assert images and all(ok for _, ok in images), images
    assert any("leaflet-image-layer" in cls for cls, _ in images)  # the bathymetry overlay

    _screenshot(driver, tmp_path / f"report-{cage_type}.png")  # the view a user first sees
    markers = driver.find_elements(By.CSS_SELECTOR, "path.geocage-station")
    stations = {s.auv_id: s for s in plan.stations}
    marked = [_auv_ids(m) for m in markers]
    assert sorted(k for ids in marked for k in ids) == sorted(stations)  # each vehicle on one marker
    positions = _station_lonlat(plan)
    for ids in marked:
        lon, lat = positions[ids[0]]
        # zoom to the marker as a user would: the capture sphere's stations are metres apart
        driver.execute_script(
            "var map = window[document.querySelector('.folium-map').id];"
            "map.closePopup(); map.setView([arguments[0], arguments[1]], 18, {animate: false});",
            lat,
            lon,
        )
        marker = driver.find_element(By.CSS_SELECTOR, f"path.geocage-auv-{ids[0]}")
        ActionChains(driver).move_to_element(marker).click().perform()
        text = wait.until(lambda d, k=ids[0]: _popup_text(d) if f"AUV {k}" in _popup_text(d) else None)
        for k in ids:
            assert f"AUV {k}" in text
            assert f"depth {stations[k].depth_m:.1f} m" in text
        assert "ETA" in text
    if cage_type == "capturing":
        assert any(len(ids) == 2 for ids in marked)  # top and bottom of the sphere share a marker

    driver.execute_script(
        "var map = window[document.querySelector('.folium-map').id];"
        "map.setView([arguments[0], arguments[1]], 16, {animate: false});",
        *positions[marked[-1][0]][::-1],  # the marker whose popup is open
    )
    time.sleep(0.5)  # let the popup fade-in finish before the screenshot
    shot = tmp_path / f"report-{cage_type}-popup.png"
    _screenshot(driver, shot)
    assert shot.stat().st_size > 10_000

    # the measure tool: a two-point line gives a distance (and loads no marker images)
    result = _measure_a_line(driver)
    assert re.search(r"Linear measurement\s+[\d,]+ Meters", result), result
    assert _problems(driver) == []


def test_two_phase_and_cannot_close_reports_in_the_browser(driver, terrain, tmp_path):
    containing = make_containing_plan(terrain)
    two = dataclasses.replace(make_capturing_plan(terrain), earlier=(containing,))
    _open(driver, write_report(two, terrain, tmp_path / "two.html"))
    wait = WebDriverWait(driver, 20)
    wait.until(ec.presence_of_element_located((By.CSS_SELECTOR, ".leaflet-control-layers")))
    names = {
        e.text.strip()
        for e in driver.find_elements(By.CSS_SELECTOR, ".leaflet-control-layers-overlays label")
    }
    for i, kind in enumerate(("containing", "capturing")):
        assert f"Cage — phase {i + 1} ({kind})" in names
        assert f"Contaminated area — phase {i + 1} ({kind})" in names
    heads = [e.text for e in driver.find_elements(By.CSS_SELECTOR, ".geocage-legend-phase")]
    assert heads == ["Phase 1: containing", "Phase 2: capturing"]
    figures = [
        e.get_attribute("alt") for e in driver.find_elements(By.CSS_SELECTOR, ".geocage-page figure img")
    ]
    assert "Seabed along the cage wall" in figures and "Timeline: vehicles against the entity" in figures
    assert all(driver.execute_script("return Array.from(document.images).map(i => i.naturalWidth > 0)"))
    _screenshot(driver, tmp_path / "report-two-phase.png")
    assert _problems(driver) == []

    late = dataclasses.replace(
        containing,
        summary={
            **containing.summary,
            "reachable": False,
            "containment_margin_s": -300.0,
            "advice": "deploy earlier",
        },
    )
    _open(driver, write_report(late, terrain, tmp_path / "late.html"))
    banner = wait.until(ec.presence_of_element_located((By.CSS_SELECTOR, ".geocage-decision.geocage-red")))
    assert banner.is_displayed() and "Cannot close" in banner.text and "deploy earlier" in banner.text
    colour = banner.find_element(By.CSS_SELECTOR, ".geocage-headline").value_of_css_property("color")
    red, green, blue = (int(v) for v in re.findall(r"\d+", colour)[:3])
    assert red > 150 and green < 80 and blue < 80, colour
    assert not driver.find_elements(By.CSS_SELECTOR, "table.geocage-vehicles")  # no mission table
    _screenshot(driver, tmp_path / "report-cannot-close.png")
    assert _problems(driver) == []


def test_harness_catches_cdn_loads_and_script_errors(driver, tmp_path):
    page = tmp_path / "bad.html"
    page.write_text(
        "<html><head><script src='https://cdn.invalid/leaflet.js'></script></head>"
        "<body><script>throw new Error('boom');</script></body></html>"
    )
    _open(driver, page)
    problems = _problems(driver)
    assert any("request to https://cdn.invalid/leaflet.js" in p for p in problems)
    assert any("failed request" in p for p in problems)
    assert any("boom" in p for p in problems)
