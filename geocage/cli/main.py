"""The ``geocage`` command line: thin click commands over library functions.

Each command parses its options, loads the config, calls one library
function and writes outputs atomically. Errors map to exit codes as
../shared/CONTRACT.md fixes: 2 for bad input (:class:`InputError` and click's
usage errors), 1 for an infeasible plan or any other failure (an unexpected
exception is reported on one line as an internal error); no traceback unless
``-v``.
"""

from __future__ import annotations

import contextlib
import copy
import functools
import importlib
import json
import logging
import math
import signal
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import click

from geocage import __version__
from geocage.errors import GeocageError, InputError

__all__ = ["cli", "main"]

logger = logging.getLogger("geocage")


class _StderrHandler(logging.Handler):
    """Writes to whatever ``sys.stderr`` is at the time of the record (click's test runner swaps it).

    While a progress bar is on the terminal the line goes through ``tqdm.write``,
    which clears the bar, prints the line and redraws the bar below it (what
    tqdm's ``logging_redirect_tqdm`` does for a StreamHandler), so log lines and
    bars never run into each other.
    """

    def emit(self, record: logging.LogRecord) -> None:
        try:
            text = self.format(record)
            if _bars_shown():
                from tqdm import tqdm

                tqdm.write(text, file=sys.stderr)
            else:
                click.echo(text, err=True)
        except Exception:  # logging must never raise; report like logging.Handler does
            self.handleError(record)


def _bars_shown() -> bool:
    tqdm = sys.modules.get("tqdm")
    instances = getattr(getattr(tqdm, "tqdm", None), "_instances", None)
    return bool(instances) and any(not getattr(bar, "disable", True) for bar in list(instances))


def _configure_logging(verbosity: int) -> None:
    """Log to stderr: warnings only (-q), one line per stage (default), everything (-v, with names).

    Also sets the progress hook of :mod:`geocage.progress`: tqdm bars on stderr,
    none with -q or when stderr is not a terminal (a pipe, a log file, CI).
    """
    level = {-1: logging.WARNING, 0: logging.INFO, 1: logging.DEBUG}.get(max(-1, min(1, verbosity)))
    handler = _StderrHandler()
    handler.setFormatter(
        logging.Formatter("%(levelname)s %(name)s: %(message)s" if verbosity > 0 else "%(message)s")
    )
    root = logging.getLogger("geocage")
    root.handlers[:] = [handler]
    root.setLevel(level)
    root.propagate = False
    from geocage.progress import set_progress_hook

    set_progress_hook(_tqdm_bar if verbosity >= 0 else None)


@contextlib.contextmanager
def _tqdm_bar(what: str, total: int | None, unit: str):
    """The CLI's progress hook: a tqdm bar on stderr that vanishes when its loop ends."""
    from tqdm import tqdm

    shown = sys.stderr.isatty() and logging.getLogger("geocage").getEffectiveLevel() <= logging.INFO
    with tqdm(
        desc=what, total=total, unit=f" {unit}", disable=not shown, leave=False, file=sys.stderr,
        dynamic_ncols=True,
    ) as bar:  # fmt: skip

        def update(n: int = 1, *, note: str | None = None) -> None:
            bar.update(n)
            if note:
                bar.set_postfix_str(note, refresh=False)

        yield update


def _root_counts() -> tuple[int, int]:
    """The -v and -q counts given before the subcommand (``geocage -v plan ...``)."""
    ctx = click.get_current_context(silent=True)
    params = ctx.find_root().params if ctx is not None else {}
    return int(params.get("verbose") or 0), int(params.get("quiet") or 0)


def _one_line(exc: BaseException) -> str:
    """An exception's message on one line (a message is one line by contract; library text may not be)."""
    return " ".join(str(exc).split()) or type(exc).__name__


def _verbosity_options(func: Callable[..., Any]) -> Callable[..., Any]:
    """Add -v/-q to a command and map geocage errors to exit codes."""

    @click.option("-v", "--verbose", count=True, help="More log output; -v also shows tracebacks.")
    @click.option("-q", "--quiet", count=True, help="Only warnings and errors.")
    @functools.wraps(func)
    def wrapper(*args: Any, verbose: int, quiet: int, **kwargs: Any) -> Any:
        before_v, before_q = _root_counts()
        verbose, quiet = verbose + before_v, quiet + before_q
        verbosity = verbose - quiet
        _configure_logging(verbosity)
        try:
            return func(*args, **kwargs)
        except InputError as exc:
            if verbose:
                logger.exception("bad input")
            click.echo(f"geocage: error: {_one_line(exc)}", err=True)
            sys.exit(2)
        except GeocageError as exc:
            if verbose:
                logger.exception("failed")
            click.echo(f"geocage: {_one_line(exc)}", err=True)
            sys.exit(1)
        except OSError as exc:
            if verbose:
                logger.exception("I/O error")
            click.echo(f"geocage: error: {_one_line(exc)}", err=True)
            sys.exit(1)
        except (click.ClickException, click.exceptions.Exit, click.Abort):
            raise  # click's own: usage errors (exit 2), ctx.exit(), Ctrl-C at a prompt
        except Exception as exc:  # a bug, not the user's input: still no traceback without -v
            if verbose:
                logger.exception("internal error")
            click.echo(
                f"geocage: internal error: {type(exc).__name__}: {_one_line(exc)}; "
                "run again with -v for the traceback and report it",
                err=True,
            )
            sys.exit(1)

    return wrapper


# Commands defined in geocage.cli.sphere, loaded when run: importing them pulls in the capture
# and cover stages (numba kernels, several seconds), which `geocage --help` and `verify` never need.
_LAZY_COMMANDS = {
    "sphere": "The capturing cage for N vehicles in open water.",
    "table1": "Re-compute the paper's Table I and the cage radius each rule gives.",
    "sweep": "The fewest AUVs that cage a sighting anywhere in a survey (on Dask).",
}


class _LazyGroup(click.Group):
    """A click group whose sphere commands are imported only when one of them is run."""

    def list_commands(self, ctx: click.Context) -> list[str]:
        return sorted({*super().list_commands(ctx), *_LAZY_COMMANDS})

    def get_command(self, ctx: click.Context, cmd_name: str) -> click.Command | None:
        if cmd_name == "sweep" and cmd_name not in self.commands:
            from geocage.cli.sweep import sweep  # Dask and the planner load only for a sweep

            self.add_command(_adopt(sweep))
        elif cmd_name in _LAZY_COMMANDS and cmd_name not in self.commands:
            _register_sphere_commands()
        return super().get_command(ctx, cmd_name)

    def format_commands(self, ctx: click.Context, formatter: click.HelpFormatter) -> None:
        """As click's, with the lazy commands' help from :data:`_LAZY_COMMANDS` (nothing imported)."""
        commands = []
        for name in self.list_commands(ctx):
            if name in _LAZY_COMMANDS and name not in self.commands:
                commands.append((name, click.Command(name, help=_LAZY_COMMANDS[name])))
                continue
            command = self.get_command(ctx, name)
            if command is not None and not command.hidden:
                commands.append((name, command))
        if commands:
            limit = formatter.width - 6 - max(len(name) for name, _ in commands)
            with formatter.section("Commands"):
                formatter.write_dl([(name, command.get_short_help_str(limit)) for name, command in commands])


@click.group(cls=_LazyGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="geocage")
@click.option("-v", "--verbose", count=True, help="More log output, for every command (same as after it).")
@click.option(
    "-q", "--quiet", count=True, help="Only warnings and errors, no progress bars (same as after it)."
)
def cli(verbose: int, quiet: int) -> None:
    """Plan how a fleet of AUVs cages and captures an underwater entity.

    Real bathymetry and coastlines in; cage lines, stations and AUV routes out
    as GeoJSON, KML, QGroundControl plans, GPX and an HTML report.
    """


@contextlib.contextmanager
def _progress(what: str, *, unit: str):
    """A bar for the design-time search, fed by the planner's ``on_evaluated`` callback."""
    from geocage.progress import progress

    with progress(what, unit=unit) as update:

        def step(entry: dict[str, Any]) -> None:
            update(1, note=f"T={entry.get('design_s', 0):.0f} s {'ok' if entry.get('feasible') else '-'}")

        yield step


def _log_plan_stages(summary: dict[str, Any]) -> None:
    """The search, cover and assignment figures of the plan made, one INFO line each."""
    trace = [e for e in summary.get("search") or [] if isinstance(e, dict)]
    ok = sum(1 for e in trace if e.get("feasible"))
    design = summary.get("design_time_s")
    chosen = f"chosen {design:,.0f} s" if isinstance(design, int | float) else "none chosen"
    logger.info("search: %d design times, %d close in time; %s", len(trace), ok, chosen)
    gap = summary.get("cover_gap")
    logger.info(
        "cover: %s stations on %s m of wall (%s m²), at most %s above the lower bound",
        summary.get("auv_count"),
        _fmt(summary.get("cage_length_m")),
        _fmt(summary.get("wall_area_m2")),
        f"{100 * gap:.1f} %" if isinstance(gap, int | float) else "–",
    )
    logger.info(
        "assignment: %s of %s AUVs, slowest arrives after %s s, margin %s s",
        summary.get("auv_count"),
        summary.get("auvs_available"),
        _fmt(summary.get("bottleneck_eta_s")),
        _fmt(summary.get("containment_margin_s")),
    )


def _fmt(value: Any) -> str:
    return f"{value:,.0f}" if isinstance(value, int | float) and math.isfinite(value) else "–"


@cli.command()
@click.option(
    "--out",
    "out_dir",
    required=True,
    type=click.Path(file_okay=False, path_type=Path),
    help="Folder to write the sample GeoTIFF and coastline shapefile into.",
)
@click.option("--overwrite", is_flag=True, help="Replace existing files.")
@_verbosity_options
def sample(out_dir: Path, overwrite: bool) -> None:
    """Write the embedded real sample survey (Salish Sea) into OUT."""
    from geocage.report.outputs import check_output_usable
    from geocage.terrain.sample import write_sample

    check_output_usable(out_dir)
    try:
        raster, coast = write_sample(out_dir, overwrite=overwrite)
    except OSError as exc:  # e.g. a folder the system refuses entries in (/proc)
        msg = f"--out {out_dir}: cannot write there ({exc.strerror or exc}); give a folder you can write to"
        raise InputError(msg) from exc
    click.echo(f"wrote {raster} and {coast}")


_set_option = click.option(
    "--set",
    "overrides",
    multiple=True,
    metavar="KEY=VALUE",
    help="Override a config value, e.g. --set entity.speed_m_s=1.2 (repeatable).",
)


class _Signalled(BaseException):
    """SIGTERM or SIGHUP during a run: unwinds like KeyboardInterrupt, so temporary files are removed."""

    def __init__(self, signum: int) -> None:
        super().__init__(signum)
        self.signum = signum


@contextlib.contextmanager
def _ends_cleanly():
    """SIGTERM and SIGHUP handled like SIGINT while a command plans and writes.

    Each raises :class:`_Signalled` where the program is, so the ``finally``
    blocks of the writers remove their temporary folders and the output
    lock; the command then exits 128 + the signal (143 for SIGTERM, 129 for
    SIGHUP, 130 for SIGINT) with one line.
    """

    def handler(signum: int, _frame: Any) -> None:
        for s in old:  # one stop is enough: a repeated signal must not cut the clean-up short
            signal.signal(s, signal.SIG_IGN)
        raise _Signalled(signum)

    old = {s: signal.signal(s, handler) for s in (signal.SIGTERM, signal.SIGHUP)}
    try:
        yield
    except (_Signalled, KeyboardInterrupt) as exc:
        signum = exc.signum if isinstance(exc, _Signalled) else signal.SIGINT
        name = signal.Signals(signum).name
        click.echo(f"geocage: stopped by {name}; nothing half-written is left", err=True)
        sys.exit(128 + int(signum))
    finally:
        for s, h in old.items():
            signal.signal(s, h)


@cli.command()
@click.argument("config", type=click.Path(dir_okay=False, path_type=Path))
@click.option(
    "--out",
    "out_dir",
    required=True,
    type=click.Path(file_okay=False, path_type=Path),
    help="Folder for plan.geojson, plan.kml, the missions (mission-auv<K>.plan; phase<N>-contain/ and "
    "phase<N>-capture/ for a two-phase plan), routes.gpx, report.html, summary.json.",
)
@click.option("--overwrite", is_flag=True, help="Replace existing output files.")
@_set_option
@_verbosity_options
def plan(config: Path, out_dir: Path, overwrite: bool, overrides: tuple[str, ...]) -> None:
    """Plan the cage for one scenario CONFIG and write the plan files."""
    from geocage.config import load_config
    from geocage.errors import InfeasibleError
    from geocage.plan.planner import plan_scenario
    from geocage.report.outputs import (
        check_output_usable,
        check_outputs_free,
        claim_output,
        missions_summary,
        write_plan_files,
        write_unplanned_files,
    )

    check_output_usable(out_dir)
    cfg = load_config(config, overrides=list(overrides))
    with _ends_cleanly(), claim_output(out_dir):
        check_outputs_free(out_dir, overwrite=overwrite)
        try:
            with _progress("cage search", unit="design time") as step:
                result = plan_scenario(cfg, on_evaluated=lambda entry: step(entry))
            _log_plan_stages(result.plan.summary)
        except InfeasibleError as exc:  # no plan at all: still say why, in summary.json and report.html
            write_unplanned_files(cfg, str(exc), out_dir, overwrite=overwrite)
            click.echo(f"wrote summary.json and report.html to {out_dir} (no plan, nothing to fly)")
            raise
        paths = write_plan_files(
            result.plan, result.terrain, out_dir, overwrite=overwrite, figures=result.figures,
            hold_s=cfg.missions.hold_s,
        )  # fmt: skip
    summary = result.plan.summary
    capture = summary.get("capture") or {}
    if summary.get("cage_type") == "capturing":
        what = (
            f"capturing {capture.get('shape', 'sphere')}, radius {capture.get('radius_m', math.nan):,.0f} m"
        )
    else:
        what = f"containing cage, wall {summary.get('wall_area_m2', 0):,.0f} m²"
    click.echo(
        f"{what}: {summary.get('auv_count')} AUVs, reachable={summary.get('reachable')}, "
        f"margin {summary.get('containment_margin_s', math.nan):,.0f} s"
    )
    click.echo(f"open {out_dir / 'report.html'} ({len(paths)} files in {out_dir})")
    if not summary.get("reachable", False):
        click.echo(
            "geocage: the fleet cannot close this cage in time; no missions written: "
            f"{summary.get('advice')}",
            err=True,
        )
        sys.exit(1)
    for m in missions_summary(result.plan, hold_s=cfg.missions.hold_s):
        where = f"{m['folder']}/" if m["folder"] != "." else "mission-auv<K>.plan"
        click.echo(
            f"phase {m['phase']} ({m['cage_type']}): {where} for AUVs {_ids(m['auv_ids'])}: start at "
            f"{m['start_at']}, {m['fly_from']}; on station by {m['on_station_by']}; hold {m['hold']}"
        )


def _ids(ids: list[int]) -> str:
    return ", ".join(map(str, ids)) if len(ids) <= 12 else f"{ids[0]}, {ids[1]}, … {ids[-1]} ({len(ids)})"


@cli.command()
@click.argument("config", type=click.Path(dir_okay=False, path_type=Path))
@click.option(
    "--out",
    "out_dir",
    required=True,
    type=click.Path(file_okay=False, path_type=Path),
    help="Folder for timeline.json and each phase's plan files under phase-K/.",
)
@click.option(
    "--seed",
    default=0,
    show_default=True,
    type=click.IntRange(min=0),
    help="Random seed of the entity's motion (0 or more).",
)
@click.option("--overwrite", is_flag=True, help="Replace existing output files.")
@_set_option
@_verbosity_options
def simulate(config: Path, out_dir: Path, seed: int, overwrite: bool, overrides: tuple[str, ...]) -> None:
    """Run the cage-and-capture loop over time on CONFIG's terrain."""
    from geocage.config import load_config
    from geocage.report.outputs import check_output_usable, claim_output
    from geocage.simulate.simulation import check_output_free, run_simulation, write_simulation

    check_output_usable(out_dir)
    cfg = load_config(config, overrides=list(overrides))
    with _ends_cleanly(), claim_output(out_dir):
        check_output_free(out_dir, overwrite=overwrite)
        result = run_simulation(cfg, seed=seed)
        write_simulation(result, out_dir, overwrite=overwrite)
    click.echo(f"outcome: {result.outcome}; wrote {out_dir / 'timeline.json'}")
    if result.outcome == "not_containable":  # no plan could hold the entity: an infeasible plan
        click.echo(f"geocage: {result.message}", err=True)
        sys.exit(1)


@cli.command()
@click.argument("plan_dir", type=click.Path(file_okay=False, exists=False, path_type=Path))
@click.option("--json", "as_json", is_flag=True, help="Print the result as one JSON object.")
@_verbosity_options
def verify(plan_dir: Path, as_json: bool) -> None:
    """Re-check a written plan in PLAN_DIR against its terrain; exit 1 if the cage leaks."""
    from geocage.verify.check import verify_plan

    result = verify_plan(plan_dir)
    if as_json:
        click.echo(json.dumps(result.to_dict()))
    else:
        click.echo(result.message)
    if not result.closed:
        sys.exit(1)


def _adopt(command: click.Command) -> click.Command:
    """A copy of a command defined elsewhere with the shared -v/-q options and exit-code mapping."""
    callback = command.callback
    if callback is None:
        msg = f"command {command.name} has no callback"
        raise TypeError(msg)

    @_verbosity_options
    @functools.wraps(callback)
    def wrapped(*args: Any, **kwargs: Any) -> Any:
        return callback(*args, **kwargs)

    adopted = copy.copy(command)
    extra = [p for p in wrapped.__click_params__ if p.name in ("verbose", "quiet")]
    adopted.params = [*command.params, *extra]
    adopted.callback = wrapped
    return adopted


def _register_sphere_commands() -> None:
    from geocage.cli.sphere import sphere, table1

    # the package (loaded: it imported this module) binds the sphere names it re-exports
    importlib.import_module("geocage.cli").bind_sphere_names()
    cli.add_command(_adopt(sphere))
    cli.add_command(_adopt(table1))


def main() -> None:
    """Console-script entry point."""
    cli(prog_name="geocage")
