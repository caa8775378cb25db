"""The ``potatodem`` command line: parse options, call the workflows, print. No science."""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import click

from potatodem import __version__
from potatodem.errors import PotatodemError
from potatodem.presets import PRESETS

DEFAULT_RESULTS = Path("potatodem-results")


class Potatodem(click.Group):
    """Every user-facing error is one line on stderr and exit code 2."""

    def main(self, *args, **kwargs):
        try:
            return super().main(*args, standalone_mode=False, **kwargs)
        except PotatodemError as exc:
            click.echo(f"potatodem: error: {exc}", err=True)
            sys.exit(2)
        except click.exceptions.Abort:
            click.echo(
                "potatodem: interrupted; finished runs are kept and will be reused", err=True
            )
            sys.exit(130)
        except click.ClickException as exc:
            exc.show()
            sys.exit(exc.exit_code)
        except click.exceptions.Exit as exc:
            sys.exit(exc.exit_code)


def _stderr(line: str) -> None:
    click.echo(line, err=True)


def _quiet(line: str) -> None:
    pass


def _results_dir(out: Path | None, dataset_name: str) -> Path:
    return Path(out) if out else DEFAULT_RESULTS / dataset_name


def _runs_dir(runs: Path | None) -> Path:
    if runs:
        return Path(runs)
    return Path(os.environ.get("POTATODEM_RUNS", DEFAULT_RESULTS / "runs"))


@click.group(cls=Potatodem, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="potatodem")
def main():
    """Calibrate DEM (LIGGGHTS) parameters of cut seed potato tubers from lab tests."""


@main.command("datasets")
def datasets_command():
    """List the bundled datasets."""
    from potatodem.datasets import bundled_dataset_names, load_dataset

    for name in bundled_dataset_names():
        ds = load_dataset(name)
        click.echo(f"{name}\t{ds.get('dataset.cultivar', '')}\t{ds.root}")


@main.command("check")
@click.argument("dataset")
def check_command(dataset):
    """Validate DATASET (a bundled name or a directory) and list its recordings."""
    from potatodem.datasets import load_dataset

    ds = load_dataset(dataset)
    click.echo(f"dataset {ds.name} at {ds.root}: valid")
    for test, rec in sorted(ds.recordings.items()):
        status = ds.get(f"tests.{test}.status", "measured")
        click.echo(
            f"  {test:18s} {rec.grain:9s} {len(rec.table):3d} rows  {status}  {rec.path.name}"
        )
    if ds.assumptions:
        click.echo(f"  {len(ds.assumptions)} assumed values (not measured):")
        for key, why in sorted(ds.assumptions.items()):
            click.echo(f"    {key}: {why}")


def _dataset_option(f):
    return click.option(
        "--dataset",
        "dataset_name",
        default="dutch15",
        show_default=True,
        help="Bundled dataset name or dataset directory.",
    )(f)


def _out_option(f):
    return click.option(
        "--out",
        type=click.Path(file_okay=False, path_type=Path),
        default=None,
        help="Results folder [default: potatodem-results/<dataset>].",
    )(f)


def _preset_option(f):
    return click.option(
        "--preset",
        type=click.Choice(list(PRESETS)),
        default="quick",
        show_default=True,
        help="Fidelity: clump resolution, sweep size, output rate.",
    )(f)


@main.command("measure")
@click.argument("dataset", default="dutch15")
@_out_option
@click.option("--json", "as_json", is_flag=True, help="Print the result as JSON on stdout.")
def measure_command(dataset, out, as_json):
    """Intrinsic properties from DATASET's specimens table: classes, sizes, shape index,
    density (water displacement) and moisture (wet basis)."""
    from potatodem.datasets import load_dataset
    from potatodem.intrinsic import measure_intrinsic, summary, write_intrinsic

    ds = load_dataset(dataset)
    result = measure_intrinsic(ds)
    write_intrinsic(result, _results_dir(out, ds.name) / "intrinsic")
    click.echo(
        json.dumps(result, indent=2, sort_keys=True, default=str) if as_json else summary(result)
    )


@main.group("shapes")
def shapes():
    """The cut-tuber clump library: eight subtypes by number of cut faces."""


@shapes.command("build")
@_dataset_option
@_preset_option
@click.option(
    "--spheres",
    type=click.IntRange(2, 500),
    default=None,
    help="Spheres per clump [default: from the preset].",
)
@_out_option
@click.option("--json", "as_json", is_flag=True, help="Print the result as JSON on stdout.")
def shapes_build(dataset_name, preset, spheres, out, as_json):
    """Build the eight clumps at the dataset's mean sizes; write clump files and errors."""
    from potatodem.datasets import load_dataset
    from potatodem.presets import get_preset
    from potatodem.workflows.shapes import build_library, summary

    ds = load_dataset(dataset_name)
    result = build_library(
        ds, get_preset(preset), _results_dir(out, ds.name) / "shapes", n_spheres=spheres
    )
    result.pop("_clumps")
    click.echo(json.dumps(result, indent=2, sort_keys=True) if as_json else summary(result))


@shapes.command("show")
@_dataset_option
@_preset_option
@click.option(
    "--spheres",
    type=click.IntRange(2, 500),
    default=None,
    help="Spheres per clump [default: from the preset].",
)
@_out_option
def shapes_show(dataset_name, preset, spheres, out):
    """A PNG of the eight clumps side by side, cut faces coloured (no display needed)."""
    from potatodem.datasets import load_dataset
    from potatodem.presets import get_preset
    from potatodem.shapes.render import render_clumps
    from potatodem.workflows.shapes import build_library

    ds = load_dataset(dataset_name)
    folder = _results_dir(out, ds.name) / "shapes"
    result = build_library(ds, get_preset(preset), folder, n_spheres=spheres)
    path = render_clumps(result["_clumps"], folder / "clumps.png")
    click.echo(str(path))


@main.group("calibrate")
def calibrate():
    """Calibrate contact parameters against a dataset's recordings."""


@calibrate.command("restitution")
@click.option(
    "--pair",
    type=click.Choice(["tuber-steel", "tuber-tuber"]),
    default="tuber-steel",
    show_default=True,
    help="Contact pair: tuber-steel from the drop test, tuber-tuber from the pendulum "
    "(two spheres in a semicircular guide).",
)
@click.option(
    "--dataset",
    "dataset_name",
    default="dutch15",
    show_default=True,
    help="Bundled dataset name or dataset directory.",
)
@click.option(
    "--preset",
    type=click.Choice(list(PRESETS)),
    default="quick",
    show_default=True,
    help="Fidelity: clump resolution, sweep size, output rate.",
)
@click.option(
    "--range",
    "sweep_range",
    type=(float, float),
    default=None,
    metavar="LOW HIGH",
    help="Swept restitution range [default: the dataset's: 0.684-0.726 for the drop, "
    "0.74-0.83 for the guide]; widened automatically if it misses the measurement.",
)
@click.option(
    "--points",
    type=click.IntRange(3, 50),
    default=None,
    help="Sweep points [default: from the preset].",
)
@click.option(
    "--height",
    "height_mm",
    type=click.FloatRange(min=1.0),
    default=None,
    help="Calibration release height in mm [default: the dataset's: 350 for the drop, "
    "100 for the guide].",
)
@click.option(
    "--out",
    type=click.Path(file_okay=False, path_type=Path),
    default=None,
    help="Results folder [default: potatodem-results/<dataset>].",
)
@click.option(
    "--runs",
    type=click.Path(file_okay=False, path_type=Path),
    default=None,
    help="Run store shared by all commands [default: $POTATODEM_RUNS or potatodem-results/runs].",
)
@click.option(
    "--workers",
    type=click.IntRange(1, 256),
    default=None,
    help="LIGGGHTS processes at a time [default: number of cores].",
)
@click.option("--json", "as_json", is_flag=True, help="Print the result as JSON on stdout.")
@click.option("--quiet", is_flag=True, help="No progress lines.")
def calibrate_restitution(
    pair, dataset_name, preset, sweep_range, points, height_mm, out, runs, workers, as_json, quiet
):
    """Calibrate a restitution coefficient: sweep, fit, invert, confirm, validate."""
    from potatodem.campaign import RunStore, default_workers
    from potatodem.datasets import load_dataset
    from potatodem.presets import get_preset

    dataset = load_dataset(dataset_name)
    out_dir = _results_dir(out, dataset.name) / f"restitution-{pair}"
    report = _quiet if quiet else _stderr
    if pair == "tuber-steel":
        from potatodem.report_text import restitution_summary as summary
        from potatodem.workflows.restitution import calibrate_tuber_steel as calibrate
    else:
        from potatodem.workflows.guide import calibrate_tuber_tuber as calibrate
        from potatodem.workflows.guide import summary
    result = calibrate(
        dataset,
        get_preset(preset),
        RunStore(_runs_dir(runs)),
        out_dir,
        sweep_range=sweep_range,
        n_points=points,
        height_mm=height_mm,
        workers=workers or default_workers(),
        report=report,
    )
    click.echo(json.dumps(result, indent=2, sort_keys=True) if as_json else summary(result))


@calibrate.command("friction")
@click.option(
    "--mode",
    type=click.Choice(["sliding", "rolling"]),
    default="sliding",
    show_default=True,
    help="Static (sliding) or rolling friction against steel.",
)
@_dataset_option
@_preset_option
@click.option(
    "--range",
    "sweep_range",
    type=(float, float),
    default=None,
    metavar="LOW HIGH",
    help="Swept coefficient range [default: the dataset's]; widened automatically "
    "if it misses the measured angle.",
)
@click.option(
    "--points",
    type=click.IntRange(3, 50),
    default=None,
    help="Sweep points [default: from the preset].",
)
@_out_option
@click.option(
    "--runs",
    type=click.Path(file_okay=False, path_type=Path),
    default=None,
    help="Run store [default: $POTATODEM_RUNS or potatodem-results/runs].",
)
@click.option(
    "--workers",
    type=click.IntRange(1, 256),
    default=None,
    help="LIGGGHTS processes at a time [default: number of cores].",
)
@click.option("--json", "as_json", is_flag=True, help="Print the result as JSON on stdout.")
@click.option("--quiet", is_flag=True, help="No progress lines.")
def calibrate_friction_command(
    mode, dataset_name, preset, sweep_range, points, out, runs, workers, as_json, quiet
):
    """Calibrate tuber-steel friction from the tilting plane: onset angle vs coefficient."""
    from potatodem.campaign import RunStore, default_workers
    from potatodem.datasets import load_dataset
    from potatodem.presets import get_preset
    from potatodem.workflows.friction import calibrate_friction, summary

    dataset = load_dataset(dataset_name)
    results = _results_dir(out, dataset.name)
    result = calibrate_friction(
        dataset,
        mode,
        get_preset(preset),
        RunStore(_runs_dir(runs)),
        results / f"friction-{mode}",
        results_dir=results,
        sweep_range=sweep_range,
        n_points=points,
        workers=workers or default_workers(),
        report=_quiet if quiet else _stderr,
    )
    click.echo(json.dumps(result, indent=2, sort_keys=True) if as_json else summary(result))


if __name__ == "__main__":  # pragma: no cover
    main()
