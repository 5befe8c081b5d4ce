"""The command line's logs, progress bars and options: quiet library, -v/-q anywhere, help everywhere.

The library configures no logging and draws nothing: a long loop reports
through :mod:`geocage.progress`, a no-op unless the CLI set its hook. The
CLI logs one line per stage, takes ``-v``/``-q`` before the subcommand as
well as after it, shows bars only on a terminal and never with ``-q``, and
routes log lines through ``tqdm.write`` while a bar is drawn so that they
do not run into it. Every option of every command has help text.
"""

from __future__ import annotations

import importlib
import io
import logging
import subprocess
import sys
from pathlib import Path

import click
import pytest
from click.testing import CliRunner

from geocage import progress as progress_module
from geocage.cli.main import cli

ROOT = Path(__file__).resolve().parents[1]
cli_main = importlib.import_module("geocage.cli.main")  # the module (geocage.cli.main is also a function)


@pytest.fixture(autouse=True)
def _restore_logging_and_hook():
    logger = logging.getLogger("geocage")
    handlers, level, propagate = list(logger.handlers), logger.level, logger.propagate
    hook = progress_module.set_progress_hook(None)
    progress_module.set_progress_hook(hook)
    yield
    logger.handlers[:], logger.level, logger.propagate = handlers, level, propagate
    progress_module.set_progress_hook(hook)


def _walk(command: click.Command, path: str = "geocage"):
    yield path, command
    for name, sub in getattr(command, "commands", {}).items():
        yield from _walk(sub, f"{path} {name}")


def test_every_option_of_every_command_has_help():
    missing = [
        f"{path} {param.opts[0]}"
        for path, command in _walk(cli)
        for param in command.params
        if isinstance(param, click.Option) and not (param.help or "").strip()
    ]
    assert missing == []
    assert all((command.help or "").strip() for _, command in _walk(cli))


@pytest.mark.parametrize(
    ("args", "shows_info"),
    [
        (["sphere"], True),
        (["-q", "sphere"], False),
        (["sphere", "-q"], False),
        (["-v", "sphere"], True),
        (["-v", "-q", "sphere", "-q"], False),  # counts add up wherever they stand
    ],
)
def test_verbosity_before_or_after_the_subcommand(args, shows_info):
    at = args.index("sphere") + 1
    argv = [*args[:at], "--auvs", "6", "--sensor-range-m", "1", *args[at:]]
    result = CliRunner().invoke(cli, argv)
    assert result.exit_code == 0, result.output
    level = logging.getLogger("geocage").getEffectiveLevel()
    assert (level <= logging.INFO) is shows_info
    if args[0] == "-v" and shows_info:
        assert level == logging.DEBUG


def test_dash_v_before_the_subcommand_shows_a_traceback_on_bad_input(tmp_path):
    result = CliRunner().invoke(
        cli, ["-v", "plan", str(tmp_path / "none.toml"), "--out", str(tmp_path / "o")]
    )
    assert result.exit_code == 2
    assert "Traceback" in result.output and "none.toml" in result.output
    quiet = CliRunner().invoke(cli, ["plan", str(tmp_path / "none.toml"), "--out", str(tmp_path / "o")])
    assert quiet.exit_code == 2 and "Traceback" not in quiet.output


def test_the_library_alone_logs_and_draws_nothing():
    code = (
        "from geocage.capture import capture_sphere\n"
        "from geocage.progress import progress\n"
        "capture_sphere(6, 1.0)\n"
        "with progress('x', total=3) as update:\n"
        "    update(1, note='n')\n"
        "import logging; print(len(logging.getLogger('geocage').handlers))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, check=True,
        env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"},
    )  # fmt: skip
    assert out.stdout.strip() == "0"
    assert out.stderr == ""


def test_progress_goes_to_the_hook_when_one_is_set():
    calls = []

    import contextlib

    @contextlib.contextmanager
    def hook(what, total, unit):
        calls.append(("open", what, total, unit))

        def update(n=1, *, note=None):
            calls.append(("update", n, note))

        yield update
        calls.append(("close",))

    progress_module.set_progress_hook(hook)
    with progress_module.progress("simulation", total=2, unit="step") as update:
        update(1)
        update(1, note="t=60 s")
    assert calls == [
        ("open", "simulation", 2, "step"), ("update", 1, None), ("update", 1, "t=60 s"), ("close",)
    ]  # fmt: skip
    progress_module.set_progress_hook(None)
    with progress_module.progress("quiet") as update:
        update(5)  # a no-op
    assert len(calls) == 4


def test_cli_sets_bars_off_with_quiet_and_off_the_terminal(monkeypatch):
    cli_main._configure_logging(-1)
    assert progress_module.set_progress_hook(None) is None  # -q: no bars at all
    cli_main._configure_logging(0)
    hook = progress_module.set_progress_hook(None)
    assert hook is cli_main._tqdm_bar
    stream = io.StringIO()  # not a terminal
    monkeypatch.setattr(sys, "stderr", stream)
    with hook("search", None, "design time") as update:
        update(1, note="T=60 s ok")
    assert stream.getvalue() == ""  # a pipe or a log file gets no bar


def test_log_lines_go_through_tqdm_write_while_a_bar_is_shown(monkeypatch):
    from tqdm import tqdm

    cli_main._configure_logging(0)
    written = []
    monkeypatch.setattr(tqdm, "write", classmethod(lambda cls, text, file=None, **kw: written.append(text)))
    logger = logging.getLogger("geocage.test")
    with tqdm(total=3, file=io.StringIO(), disable=False) as bar:
        logger.info("cover: 5 stations")
        bar.update(1)
    assert written == ["cover: 5 stations"]
    logger.info("after the bar")  # no bar: straight to stderr, not through tqdm
    assert written == ["cover: 5 stations"]


def test_plan_logs_one_line_per_stage_with_its_figure(caplog, monkeypatch):
    summary = {
        "search": [{"design_s": 60.0, "feasible": False}, {"design_s": 96.0, "feasible": True}],
        "design_time_s": 96.0, "auv_count": 5, "auvs_available": 8, "cage_length_m": 2100.4,
        "wall_area_m2": 48000.0, "cover_gap": 0.25, "bottleneck_eta_s": 777.3, "containment_margin_s": 466.0,
    }  # fmt: skip
    logger = logging.getLogger("geocage")
    # an earlier in-process CLI run leaves its own handlers on "geocage": only the root's capture counts
    monkeypatch.setattr(logger, "handlers", [])
    monkeypatch.setattr(logger, "propagate", True)
    with caplog.at_level(logging.INFO, logger="geocage"):
        cli_main._log_plan_stages(summary)
    lines = [r.getMessage() for r in caplog.records]
    assert lines == [
        "search: 2 design times, 1 close in time; chosen 96 s",
        "cover: 5 stations on 2,100 m of wall (48,000 m²), at most 25.0 % above the lower bound",
        "assignment: 5 of 8 AUVs, slowest arrives after 777 s, margin 466 s",
    ]


def test_the_simulation_reports_its_steps_to_the_hook(tmp_path):
    import contextlib

    import numpy as np
    from test_simulate import _bay_depth, _write_scenario

    from geocage.config import load_config
    from geocage.simulate import prepare_simulation, simulate_prepared

    rows, cols = np.random.default_rng(7).integers(24, 29, 10), np.random.default_rng(8).integers(17, 28, 10)
    starts = [(int(r), int(c)) for r, c in zip(rows, cols, strict=True)]
    path = _write_scenario(
        tmp_path, _bay_depth(), 50.0, ((20, 22, 0),), starts, deploy="00:30", fleet_speed=3.0
    )
    setup = prepare_simulation(load_config(path))
    bars = []

    @contextlib.contextmanager
    def hook(what, total, unit):
        bar = {"what": what, "total": total, "unit": unit, "done": 0}
        bars.append(bar)

        def update(n=1, *, note=None):
            bar["done"] += n

        yield update

    progress_module.set_progress_hook(hook)
    result = simulate_prepared(setup, seed=3)
    assert [b["what"] for b in bars] == ["simulation seed 3"]
    assert bars[0]["unit"] == "step" and bars[0]["total"] == setup.times_s.size - 1
    assert 0 < bars[0]["done"] <= bars[0]["total"]
    assert result.outcome in ("captured", "contained", "escaped", "not_containable")
