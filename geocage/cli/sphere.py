"""Click commands ``sphere`` and ``table1`` (registered by :mod:`geocage.cli.main`).

Thin commands over :mod:`geocage.capture.sphere` and :mod:`geocage.capture.sphere_points`:
parse, call one library function, print. Errors are left to the caller's
mapping (InputError -> exit 2). The figures of ``table1 --figures`` use
matplotlib's object API with the Agg canvas, so the global pyplot backend is
never touched.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from pathlib import Path

import click

from geocage.capture.sphere import CaptureSphere, capture_sphere
from geocage.capture.sphere_points import (
    PAPER_SENSOR_RANGE,
    POINT_SETS,
    RULES,
    Table1Row,
    cage_radius,
    simulate_damped,
    unit_points_for,
)
from geocage.capture.sphere_points import table1 as compute_table1
from geocage.errors import InputError

__all__ = ["convergence_figure", "format_table1", "radius_figure", "sphere", "table1"]

FIGURE_AUVS = range(4, 61)
MAX_SENSOR_RANGE_M = 1e6  # 1000 km: far past any sensor, and the sphere's figures stay finite
# Points above the shipped table are optimised from scratch, O(N**2) per step: 1000 ran past 5 min,
# 100,000 ran out of memory. The planner's own spheres stop at the table's 100.
MAX_SPHERE_AUVS = 500


def _format_sphere(result: CaptureSphere) -> str:
    lines = [
        f"capture sphere: {result.auvs} AUVs, sensor range {result.sensor_range_m:g} m, "
        f"{result.points} points, {result.rule} rule",
        f"  radius            {result.radius_m:12.3f} m   stations' distance from the centre",
        f"  holds             {result.enclosed_radius_m:12.3f} m   largest contaminated radius it cages",
        f"  capture radius    {result.capture_radius_m:12.3f} m   shrink down to here",
        f"  covering radius   {result.covering_radius_deg:12.4f} °   largest hole on the unit sphere",
        f"  longest edge      {result.max_edge_unit:12.6f}     Delaunay, unit sphere",
        f"  Coulomb energy    {result.energy:12.6f}",
        f"  {'station':>7} {'x_m':>12} {'y_m':>12} {'z_m (up)':>12}",
    ]
    lines += [f"  {i:>7} {x:12.3f} {y:12.3f} {z:12.3f}" for i, (x, y, z) in enumerate(result.stations_m)]
    return "\n".join(lines)


@click.command("sphere")
@click.option("--auvs", "auv_count", type=int, required=True, help="Number of vehicles N (>= 4).")
@click.option("--sensor-range-m", type=float, required=True, help="Sensor ball radius r_s in metres.")
@click.option("--points", type=click.Choice(POINT_SETS), default="auto", show_default=True,
              help="auto: thomson or covering, whichever holds more for this N (named in the output); "
                   "Thomson minimum; minimal covering radius; or one damped run (the paper).")  # fmt: skip
@click.option("--rule", type=click.Choice(RULES), default="exact", show_default=True,
              help="exact: largest hole-free radius; paper: longest edge = √3 r_s; "
                   "enclose: radius that cages the largest contaminated ball.")  # fmt: skip
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object instead of a table.")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of random starts.")
def sphere(auv_count: int, sensor_range_m: float, points: str, rule: str, as_json: bool, seed: int) -> None:
    """The capturing cage for N vehicles in open water."""
    if math.isfinite(sensor_range_m) and sensor_range_m > MAX_SENSOR_RANGE_M:  # else capture_sphere says
        msg = (
            f"--sensor-range-m {sensor_range_m:g} is out of range (over {MAX_SENSOR_RANGE_M:g} m); "
            "give the sensor's range in metres"
        )
        raise InputError(msg)
    if auv_count > MAX_SPHERE_AUVS:
        msg = (
            f"--auvs {auv_count} is over {MAX_SPHERE_AUVS}: the sphere's points are optimised in O(N^2) "
            f"per step (100,000 runs out of memory); give at most {MAX_SPHERE_AUVS} vehicles"
        )
        raise InputError(msg)
    result = capture_sphere(auv_count, sensor_range_m, points=points, rule=rule, seed=seed)
    if as_json:
        click.echo(json.dumps({**result.to_dict(), "points_option": points}))
    else:
        chosen = " (auto: the larger hole-free radius of thomson and covering)" if points == "auto" else ""
        click.echo(_format_sphere(result).replace(" points,", f" points{chosen},", 1))


def format_table1(rows: list[Table1Row]) -> str:
    """Table I (paper beside ours) and the cage radius per rule, as text."""
    out = [
        f"Max inter-agent distance (longest Delaunay edge) on the unit sphere, {rows[0].runs} runs each",
        f"{'N':>3} | {'paper mean':>10} {'std':>6} {'PS':>6} | {'damped mean':>11} {'std':>8} "
        f"{'iters':>6} {'conv':>5} | {'polished':>9} {'std':>8} | {'optimum':>8}",
    ]
    for r in rows:
        ps = f"{r.platonic_edge:6.3f}" if r.platonic_edge else f"{'-':>6}"
        out.append(
            f"{r.auvs:>3} | {r.paper_md_mean:10.3f} {r.paper_md_std:6.3f} {ps} | {r.damped_md_mean:11.5f} "
            f"{r.damped_md_std:8.1e} {r.damped_iterations_mean:6.0f} {r.damped_converged:5.0%} | "
            f"{r.polished_md_mean:9.5f} {r.polished_md_std:8.1e} | {r.optimum_md:8.5f}"
        )
    out += [
        "",
        "Station radius R / r_s and the contaminated radius it holds / r_s; [R for the paper's r_s = 0.5/√3]",
    ]
    out.append(f"{'N':>3} {'points':<9}| " + " | ".join(f"{rule:^26}" for rule in RULES))
    for r in rows:
        for pts in ("thomson", "covering"):
            cells = []
            for rule in RULES:
                key = f"{pts}/{rule}"
                radius, hold = r.radii_per_rs[key], r.enclosed_per_rs[key]
                cells.append(f"{radius:8.5f} {hold:8.5f} [{radius * PAPER_SENSOR_RANGE:.4f}]")
            out.append(f"{r.auvs:>3} {pts:<9}| " + " | ".join(cells))
    return "\n".join(out)


def _save_figure(fig: object, path: Path, overwrite: bool) -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    if path.exists() and not overwrite:
        msg = f"{path} exists; pass --overwrite to replace it"
        raise InputError(msg)
    FigureCanvasAgg(fig)  # type: ignore[arg-type]
    fd, tmp = tempfile.mkstemp(suffix=".png", dir=path.parent)
    os.close(fd)
    try:
        fig.savefig(tmp, dpi=120)  # type: ignore[attr-defined]
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def radius_figure(rows: list[Table1Row]) -> object:
    """Figure: cage radius / r_s against N for each point set and rule (paper's Fig. FR vs N)."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(8, 4.5))
    ax = fig.add_subplot()
    curves = [("thomson", "paper", "-o"), ("thomson", "exact", "-s"), ("covering", "exact", "-^"),
              ("covering", "paper", "--v")]  # fmt: skip
    auvs = list(FIGURE_AUVS)
    for pts, rule, style in curves:
        radii = [cage_radius(unit_points_for(n, pts), 1.0, rule=rule) for n in auvs]
        ax.plot(auvs, radii, style, ms=3, lw=1, label=f"{pts} points, {rule} rule")
    ns = [r.auvs for r in rows]
    paper = [math.sqrt(3.0) / r.paper_md_mean for r in rows]
    err = [math.sqrt(3.0) * r.paper_md_std / r.paper_md_mean**2 for r in rows]
    ax.errorbar(ns, paper, yerr=err, fmt="k*", ms=8, capsize=3, label="paper Table I (√3 / MD mean ± std)")
    ax.set_xlabel("number of AUVs N")
    ax.set_ylabel("cage radius R / r_s")
    ax.set_title(
        "Largest hole-free station radius (r_s = 1; the paper's r_s = 0.5/√3 scales by 0.2887)\n"
        "exact radius = largest contaminated radius held, with stations at R cos θ",
        fontsize=9,
    )
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    return fig


def convergence_figure(seed: int = 0) -> object:
    """Figure: max / mean / min Delaunay edge over iterations of the damped simulation, N = 6 and 10."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(8, 4))
    ax = fig.add_subplot()
    for n, colour in ((6, "tab:blue"), (10, "tab:red")):
        run = simulate_damped(n, seed=seed, record=True)
        it = range(1, len(run.max_edge) + 1)
        ax.plot(it, run.max_edge, color=colour, lw=2.2, label=f"N={n} max")
        ax.plot(it, run.mean_edge, color=colour, lw=1.2, ls="--", label=f"N={n} mean")
        ax.plot(it, run.min_edge, color=colour, lw=0.7, label=f"N={n} min")
    ax.set_xscale("log")
    ax.set_xlabel("iteration")
    ax.set_ylabel("Delaunay edge length (unit sphere)")
    ax.set_title("Damped charge simulation: inter-agent distances")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    return fig


@click.command("table1")
@click.option("--runs", type=int, default=100, show_default=True, help="Damped runs per N.")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of the random starts.")
@click.option("--figures", "figures_dir", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="Folder for cage_radius.png and convergence.png.")  # fmt: skip
@click.option("--overwrite", is_flag=True, help="Replace existing figures.")
def table1_command(runs: int, seed: int, figures_dir: Path | None, overwrite: bool) -> None:
    """Re-compute the paper's Table I and the cage radius each rule gives."""
    if figures_dir is not None:
        targets = [figures_dir / "cage_radius.png", figures_dir / "convergence.png"]
        clash = [str(p) for p in targets if p.exists()]
        if clash and not overwrite:
            msg = f"{', '.join(clash)} exist; pass --overwrite to replace them"
            raise InputError(msg)
    rows = compute_table1(runs=runs, seed=seed)
    click.echo(format_table1(rows))
    click.echo(f"(paper r_s = {PAPER_SENSOR_RANGE:.6f}; PS = Platonic-solid edge)")
    if figures_dir is not None:
        figures_dir.mkdir(parents=True, exist_ok=True)
        _save_figure(radius_figure(rows), targets[0], overwrite)
        _save_figure(convergence_figure(seed), targets[1], overwrite)
        click.echo(f"wrote {targets[0]} and {targets[1]}")


#: The name :mod:`geocage.cli.main` registers.
table1 = table1_command
