"""The ``geocage`` command line: thin click commands over library functions.

Each command parses its options, loads the config, calls one library
function and writes outputs atomically. Errors map to exit codes as
../shared/CONTRACT.md fixes: 2 for bad input (:class:`InputError` and click's
usage errors), 1 for an infeasible plan or any other failure; no traceback
unless ``-v``.
"""

from __future__ import annotations

import contextlib
import copy
import functools
import json
import logging
import math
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
    """Writes to whatever ``sys.stderr`` is at the time of the record (click's test runner swaps it)."""

    def emit(self, record: logging.LogRecord) -> None:
        try:
            click.echo(self.format(record), err=True)
        except Exception:  # logging must never raise; report like logging.Handler does
            self.handleError(record)


def _configure_logging(verbosity: int) -> None:
    level = {-1: logging.WARNING, 0: logging.INFO, 1: logging.DEBUG}.get(max(-1, min(1, verbosity)))
    handler = _StderrHandler()
    handler.setFormatter(
        logging.Formatter("%(levelname)s %(name)s: %(message)s" if verbosity > 0 else "%(message)s")
    )
    root = logging.getLogger("geocage")
    root.handlers[:] = [handler]
    root.setLevel(level)
    root.propagate = False


def _verbosity_options(func: Callable[..., Any]) -> Callable[..., Any]:
    """Add -v/-q to a command and map geocage errors to exit codes."""

    @click.option("-v", "--verbose", count=True, help="More log output; -v also shows tracebacks.")
    @click.option("-q", "--quiet", count=True, help="Only warnings and errors.")
    @functools.wraps(func)
    def wrapper(*args: Any, verbose: int, quiet: int, **kwargs: Any) -> Any:
        verbosity = verbose - quiet
        _configure_logging(verbosity)
        try:
            return func(*args, **kwargs)
        except InputError as exc:
            if verbose:
                logger.exception("bad input")
            click.echo(f"geocage: error: {exc}", err=True)
            sys.exit(2)
        except GeocageError as exc:
            if verbose:
                logger.exception("failed")
            click.echo(f"geocage: {exc}", err=True)
            sys.exit(1)
        except OSError as exc:
            if verbose:
                logger.exception("I/O error")
            click.echo(f"geocage: error: {exc}", err=True)
            sys.exit(1)

    return wrapper


# Commands defined in geocage.cli.sphere, loaded when run: importing them pulls in the capture
# and cover stages (numba kernels, several seconds), which `geocage --help` and `verify` never need.
_LAZY_COMMANDS = {
    "sphere": "The capturing cage for N vehicles in open water.",
    "table1": "Re-compute the paper's Table I and the cage radius each rule gives.",
}


class _LazyGroup(click.Group):
    """A click group whose sphere commands are imported only when one of them is run."""

    def list_commands(self, ctx: click.Context) -> list[str]:
        return sorted({*super().list_commands(ctx), *_LAZY_COMMANDS})

    def get_command(self, ctx: click.Context, cmd_name: str) -> click.Command | None:
        if cmd_name in _LAZY_COMMANDS and cmd_name not in self.commands:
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
def cli() -> None:
    """Plan how a fleet of AUVs cages and captures an underwater entity.

    Real bathymetry and coastlines in; cage lines, stations and AUV routes out
    as GeoJSON, KML, QGroundControl plans, GPX and an HTML report.
    """


@contextlib.contextmanager
def _progress(what: str, *, unit: str):
    """A tqdm bar on stderr for a library loop that reports through a callback (off with -q)."""
    from tqdm import tqdm

    quiet = logging.getLogger("geocage").getEffectiveLevel() > logging.INFO
    with tqdm(desc=what, unit=f" {unit}", disable=quiet or not sys.stderr.isatty(), leave=False) as bar:

        def step(entry: dict[str, Any]) -> None:
            bar.update(1)
            bar.set_postfix_str(
                f"T={entry.get('design_s', 0):.0f} s {'ok' if entry.get('feasible') else '-'}"
            )

        yield step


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
    from geocage.terrain.sample import write_sample

    raster, coast = write_sample(out_dir, overwrite=overwrite)
    click.echo(f"wrote {raster} and {coast}")


_set_option = click.option(
    "--set",
    "overrides",
    multiple=True,
    metavar="KEY=VALUE",
    help="Override a config value, e.g. --set entity.speed_m_s=1.2 (repeatable).",
)


@cli.command()
@click.argument("config", type=click.Path(dir_okay=False, path_type=Path))
@click.option(
    "--out",
    "out_dir",
    required=True,
    type=click.Path(file_okay=False, path_type=Path),
    help="Folder for plan.geojson, plan.kml, mission-auv<K>.plan, routes.gpx, report.html, summary.json.",
)
@click.option("--overwrite", is_flag=True, help="Replace existing output files.")
@_set_option
@_verbosity_options
def plan(config: Path, out_dir: Path, overwrite: bool, overrides: tuple[str, ...]) -> None:
    """Plan the cage for one scenario CONFIG and write the plan files."""
    from geocage.config import load_config
    from geocage.plan.planner import plan_scenario
    from geocage.report.outputs import check_outputs_free, write_plan_files

    cfg = load_config(config, overrides=list(overrides))
    check_outputs_free(out_dir, overwrite=overwrite)
    with _progress("cage search", unit="design time") as step:
        result = plan_scenario(cfg, on_evaluated=lambda entry: step(entry))
    paths = write_plan_files(
        result.plan, result.terrain, out_dir, overwrite=overwrite, figures=result.figures
    )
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
    click.echo(f"wrote {len(paths)} files to {out_dir}")
    if not summary.get("reachable", False):
        click.echo("geocage: the fleet cannot close this cage in time (see summary.json)", err=True)
        sys.exit(1)


@cli.command()
@click.argument("config", type=click.Path(dir_okay=False, path_type=Path))
@click.option("--out", "out_dir", required=True, type=click.Path(file_okay=False, path_type=Path))
@click.option("--seed", default=0, show_default=True, type=int, help="Random seed of the entity's motion.")
@click.option("--overwrite", is_flag=True, help="Replace existing output files.")
@_set_option
@_verbosity_options
def simulate(config: Path, out_dir: Path, seed: int, overwrite: bool, overrides: tuple[str, ...]) -> None:
    """Run the cage-and-capture loop over time on CONFIG's terrain."""
    from geocage.config import load_config
    from geocage.simulate.simulation import check_output_free, run_simulation, write_simulation

    cfg = load_config(config, overrides=list(overrides))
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
    from geocage.cli import bind_sphere_names
    from geocage.cli.sphere import sphere, table1

    bind_sphere_names()
    cli.add_command(_adopt(sphere))
    cli.add_command(_adopt(table1))


def main() -> None:
    """Console-script entry point."""
    cli(prog_name="geocage")
