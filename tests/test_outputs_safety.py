"""`geocage plan`'s output: never half-written, never shared, never flyable for a plan that cannot close.

Each test runs the real command in a subprocess on a small synthetic bay
(tests/test_simulate.py's scenario writer): a plan that cannot close in
time and a map on which no cage can be designed leave nothing QGroundControl
would load; two plans into one ``--out`` cannot both succeed; SIGTERM and
SIGHUP while the files are written leave no temporary folder; an unusable
``--out`` is refused before any planning.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from test_simulate import _bay_depth, _write_scenario

ROOT = Path(__file__).resolve().parents[1]


def _starts():
    rng = np.random.default_rng(7)
    return [(int(r), int(c)) for r, c in zip(rng.integers(24, 29, 10), rng.integers(17, 28, 10), strict=True)]


@pytest.fixture(scope="module")
def scenarios(tmp_path_factory) -> dict[str, Path]:
    base = tmp_path_factory.mktemp("safety")
    bay = _bay_depth()
    return {
        # containing then capturing, 10 vehicles
        "two_phase": _write_scenario(
            base / "two_phase",
            bay,
            50.0,
            ((20, 22, 0), (24, 22, 3)),
            _starts(),
            deploy="00:30",
            fleet_speed=3.0,
        ),
        # no design time's cage closes in time (at 1 m/s the dense pass finds one with 10 s to spare)
        "late": _write_scenario(
            base / "late", bay, 50.0, (20, 22), _starts(), deploy="00:30", fleet_speed=0.7
        ),
        # the fleet deploys after the entity can reach the map's edge: no cage at all
        "no_cage": _write_scenario(base / "no_cage", bay, 50.0, (20, 22), _starts(), deploy="50:00"),
    }


def _env(**extra: str) -> dict[str, str]:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    env.pop("GEOCAGE_TEST_WRITE_DELAY_S", None)
    env.update(extra)
    return env


def _plan(config: Path, out: Path, *args: str, **env: str) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "geocage", "plan", str(config), "--out", str(out), "-q", *args]
    return subprocess.Popen(cmd, env=_env(**env), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _leftovers(parent: Path) -> list[str]:
    """Temporary folders, lock files or old copies a run may have left beside its output."""
    return sorted(p.name for p in parent.iterdir() if p.name.startswith("."))


def _loadable(out: Path) -> list[Path]:
    """Every file QGroundControl would open as a mission."""
    return sorted(out.rglob("*.plan")) if out.exists() else []


# ---------------------------------------------------------------- nothing uploadable


def test_a_plan_that_cannot_close_leaves_no_mission(scenarios, tmp_path):
    out = tmp_path / "late"
    proc = _plan(scenarios["late"], out)
    _, err = proc.communicate(timeout=600)
    assert proc.returncode == 1, err
    assert "cannot close this cage in time; no missions written" in err
    assert _loadable(out) == []
    assert sorted(p.name for p in out.iterdir()) == [
        "plan.geojson",
        "plan.kml",
        "report.html",
        "summary.json",
    ]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["flyable"] is False and summary["reachable"] is False
    assert "would close" in summary["advice"] and "missions" not in summary  # what would make one
    kinds = {f["properties"]["kind"] for f in json.loads((out / "plan.geojson").read_text())["features"]}
    assert kinds == {"sighting", "contaminated_area", "cage"}  # the briefing, no station or route
    assert "<Placemark" in (out / "plan.kml").read_text() and "AUV" not in (out / "plan.kml").read_text()
    report = (out / "report.html").read_text()
    assert "id='geocage-not-flyable'" in report and "NOT FLYABLE" in report
    assert report.split("<body>", 1)[1].startswith("<div id='geocage-not-flyable'")  # at the top
    assert _leftovers(tmp_path) == []


def test_no_cage_at_all_still_says_why_and_leaves_no_mission(scenarios, tmp_path):
    out = tmp_path / "none"
    proc = _plan(scenarios["no_cage"], out)
    _, err = proc.communicate(timeout=600)
    assert proc.returncode == 1, err
    assert err.strip().splitlines()[-1].startswith("geocage: no containing cage")
    assert sorted(p.name for p in out.iterdir()) == ["report.html", "summary.json"]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["flyable"] is False and summary["decision"] == "none"
    assert "deploy earlier" in summary["advice"]
    assert summary["inputs"]["config"]["path"] == str(scenarios["no_cage"].resolve())
    assert "NOT FLYABLE" in (out / "report.html").read_text()
    assert _loadable(out) == [] and _leftovers(tmp_path) == []


def test_a_flyable_plan_says_so_and_its_sets_are_where_summary_says(scenarios, tmp_path):
    out = tmp_path / "ok"
    proc = _plan(scenarios["two_phase"], out)
    stdout, err = proc.communicate(timeout=600)
    assert proc.returncode == 0, err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["flyable"] is True
    assert [m["folder"] for m in summary["missions"]] == ["phase1-contain", "phase2-capture"]
    for m in summary["missions"]:
        assert sorted(p.name for p in (out / m["folder"]).glob("*.plan")) == sorted(
            f"mission-auv{k}.plan" for k in m["auv_ids"]
        )
        assert f"{m['folder']}/" in stdout and m["fly_from"] in stdout  # the command says when to fly each
    assert not list(out.glob("*.plan"))


# ---------------------------------------------------------------- one run per --out


def test_two_plans_into_one_out_cannot_both_succeed(scenarios, tmp_path):
    out = tmp_path / "shared"
    runs = [_plan(scenarios["two_phase"], out) for _ in range(2)]
    outputs = [p.communicate(timeout=600) for p in runs]
    results = [(p.returncode, o, e) for p, (o, e) in zip(runs, outputs, strict=True)]
    codes = sorted(code for code, _, _ in results)
    assert codes == [0, 2], results
    loser = next(e for code, _, e in results if code == 2)
    assert len(loser.strip().splitlines()) == 1 and "Traceback" not in loser
    assert "is being written by another geocage run" in loser and str(out) in loser
    summary = json.loads((out / "summary.json").read_text())
    names = {p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file()}
    assert names == {
        "plan.geojson", "plan.kml", "routes.gpx", "report.html", "summary.json",
        *(f"{m['folder']}/mission-auv{k}.plan" for m in summary["missions"] for k in m["auv_ids"]),
    }  # fmt: skip
    assert _leftovers(tmp_path) == []  # the lock is gone with its run


def test_a_second_plan_after_the_first_is_refused_without_overwrite(scenarios, tmp_path):
    out = tmp_path / "again"
    first = _plan(scenarios["late"], out)
    first.communicate(timeout=600)
    second = _plan(scenarios["late"], out)
    _, err = second.communicate(timeout=600)
    assert second.returncode == 2 and "exists" in err and "--overwrite" in err


# ---------------------------------------------------------------- signals


@pytest.mark.parametrize(("signum", "code"), [(signal.SIGTERM, 143), (signal.SIGHUP, 129)])
def test_a_signal_while_writing_leaves_nothing(scenarios, tmp_path, signum, code):
    out = tmp_path / "sig"
    proc = _plan(scenarios["two_phase"], out, GEOCAGE_TEST_WRITE_DELAY_S="1.0")
    deadline = time.monotonic() + 600
    staging = []
    while time.monotonic() < deadline and proc.poll() is None:
        staging = [p for p in tmp_path.glob(".sig.*.tmp") if any(p.iterdir())]
        if staging:
            break
        time.sleep(0.05)
    assert staging, "the run never started writing"
    proc.send_signal(signum)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == code, err
    assert err.strip().splitlines()[-1] == (
        f"geocage: stopped by {signal.Signals(signum).name}; nothing half-written is left"
    )
    assert "Traceback" not in err
    assert not out.exists()
    assert _leftovers(tmp_path) == []


# ---------------------------------------------------------------- unusable --out


def test_an_out_under_a_file_is_refused_before_any_work(scenarios, tmp_path):
    (tmp_path / "afile").write_text("x")
    started = time.monotonic()
    proc = _plan(scenarios["two_phase"], tmp_path / "afile" / "out")
    _, err = proc.communicate(timeout=600)
    assert proc.returncode == 2
    assert err.strip() == (
        f"geocage: error: --out {tmp_path / 'afile' / 'out'} lies under {tmp_path / 'afile'}, "
        "which is a file; give a folder path"
    )
    assert time.monotonic() - started < 30  # refused before the planning (about 10 s here)
    proc = _plan(scenarios["two_phase"], tmp_path / "afile")
    _, err = proc.communicate(timeout=600)
    assert proc.returncode == 2 and "is a file" in err and "Traceback" not in err  # click's usage error


@pytest.mark.skipif(os.geteuid() == 0, reason="root may write in a read-only folder")
def test_a_read_only_out_is_refused_before_any_work(scenarios, tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        proc = _plan(scenarios["two_phase"], ro / "out")
        _, err = proc.communicate(timeout=600)
    finally:
        ro.chmod(0o755)
    assert proc.returncode == 2 and "read-only" in err and len(err.strip().splitlines()) == 1
    assert list(ro.iterdir()) == []


def test_claim_output_is_exclusive_in_one_process(tmp_path):
    from geocage.errors import InputError
    from geocage.report.outputs import claim_output

    out = tmp_path / "x"
    with claim_output(out):
        assert (tmp_path / ".x.geocage-lock").read_text().strip() == str(os.getpid())
        with pytest.raises(InputError, match="being written by another geocage run"), claim_output(out):
            pass
    assert _leftovers(tmp_path) == []
    with claim_output(out):  # free again once released
        pass


@pytest.mark.parametrize(
    ("module", "call"),
    [("geocage.report.outputs.fcntl", "flock"), ("geocage.report.outputs.Path", "mkdir"),
     ("geocage.export.common.os", "open")],
    ids=["just-locked", "staging-just-made", "temp-file-just-opened"],
)  # fmt: skip
def test_a_stop_signal_just_after_a_file_is_made_leaves_nothing(tmp_path, monkeypatch, module, call):
    """SIGTERM the instant the lock, the staging folder or a temporary file exists: all are removed.

    The signal goes through the CLI's own handler (``_ends_cleanly``), which
    raises where the program is and exits 143 once the clean-up has run.
    """
    import importlib

    from _plan_fixtures import make_containing_plan, make_fixture_terrain

    from geocage.cli.main import _ends_cleanly
    from geocage.report import outputs

    terrain = make_fixture_terrain()
    plan = make_containing_plan(terrain)
    owner = getattr(importlib.import_module(module.rsplit(".", 1)[0]), module.rsplit(".", 1)[1])
    real = getattr(owner, call)
    fired = []

    def then_stopped(*args, **kwargs):
        result = real(*args, **kwargs)
        made = call == "flock" or str(args[0]).endswith(".tmp")  # the lock, the staging folder, a temp file
        if made and not fired:
            fired.append(str(args[0]))
            os.kill(os.getpid(), signal.SIGTERM)  # the handler raises at the next bytecode it may
        return result

    monkeypatch.setattr(owner, call, then_stopped)
    with pytest.raises(SystemExit) as stop, _ends_cleanly(), outputs.claim_output(tmp_path / "o") as out:
        outputs.write_plan_files(plan, terrain, out)
    monkeypatch.undo()
    assert fired and stop.value.code == 143
    assert sorted(p.name for p in tmp_path.iterdir()) == []
