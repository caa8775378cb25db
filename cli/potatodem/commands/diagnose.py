"""``potatodem diagnose`` and ``potatodem synth``.

``diagnose DATASET`` locates where the recordings (drop, pendulum, tilting plane, hopper)
and the calibrated model disagree, tests the catalogue's candidate effects in LIGGGHTS
refits, and writes ``diagnosis.json``, ``diagnosis.txt`` and the residual plots.
``synth CASE`` writes a synthetic dataset with one concealed effect (answer key beside
it).
"""

from __future__ import annotations

from pathlib import Path

import click

from potatodem.commands import options

DIAGNOSIS_DIR = "diagnose"


@click.command("diagnose")
@click.argument("dataset", required=False)
@click.option(
    "--list-effects",
    is_flag=True,
    help="Print the catalogue of candidate omitted effects: id, the LIGGGHTS switch that adds "
    "each, its parameters with ranges, its residual signature.",
)
@options.preset_option
@click.option(
    "--out",
    type=click.Path(file_okay=False, path_type=Path),
    default=None,
    help="Results folder [default: potatodem-results/<dataset>]; the diagnosis goes to "
    "its diagnose/ folder (diagnose/diagnosis.json).",
)
@click.option(
    "--bootstrap",
    type=click.IntRange(19, 10000),
    default=499,
    show_default=True,
    help="Parametric-bootstrap replicates per residual-view test.",
)
@click.option("--seed", type=int, default=0, show_default=True, help="Bootstrap seed.")
@click.option(
    "--tests",
    default=None,
    metavar="drop,guide,incline,hopper",
    help="Tests to diagnose [default: the drop and pendulum (guide) tests, the incline "
    "when the dataset has per-trial onsets (tests.incline.trials) and the hopper when it "
    "has per-test discharge times (tests.hopper.trials)].",
)
@options.campaign_options
@options.json_option(help="Print diagnosis.json on stdout.")
def diagnose_command(
    dataset, list_effects, preset, out, bootstrap, seed, tests, runs, workers, as_json, quiet
):
    """Diagnose DATASET (a bundled name or a folder): where its recordings and the
    calibrated model disagree, which omitted effect explains it, and the fit with it."""
    from potatodem.datasets import load_dataset
    from potatodem.diagnosis.catalogue import catalogue_text
    from potatodem.diagnosis.diagnose import diagnose_dataset
    from potatodem.presets import get_preset

    if list_effects:
        click.echo(catalogue_text(), nl=False)
        return
    if dataset is None:
        raise click.UsageError("give a DATASET, or --list-effects for the catalogue")
    data = load_dataset(dataset)
    folder = (out if out is not None else options.results_dir(None, data.name)) / DIAGNOSIS_DIR
    result = diagnose_dataset(
        data,
        get_preset(preset),
        options.run_store(runs),
        folder,
        workers=workers,
        bootstrap=bootstrap,
        seed=seed,
        report=options.reporter(quiet),
        tests=tuple(t.strip() for t in tests.split(",") if t.strip()) if tests else None,
    )
    if options.emit(result, as_json):
        return
    click.echo(f"verdict: {result['verdict']}")
    if result["accepted"]:
        click.echo(f"accepted: {', '.join(result['accepted'])}")
    click.echo(result["statement"])
    click.echo(str(folder / "diagnosis.json"))


def _synth_text(case: str, test: str, answer: dict, dataset_dir) -> str:
    """How the synthetic case hides its effect from a conventional calibration, and where
    its dataset is."""
    return f"{_concealment_line(case, test, answer['concealment'])}\n{dataset_dir}"


def _concealment_line(case: str, test: str, c: dict) -> str:
    if test == "drop":
        return (
            f"{case}: conventional restitution {c['conventional_restitution']:.3f} matches "
            f"every mean rebound within {c['worst_sd']:.2f} sd (concealed)"
        )
    if test == "guide":
        return (
            f"{case}: conventional restitution {c['conventional_restitution']:.3f} matches "
            f"every mean target rise within {c['worst_sd']:.2f} sd (concealed)"
        )
    if test == "hopper":
        return (
            f"{case}: conventional amplitude gain {c['conventional_gain']:.3f} matches every "
            f"mean discharge time within {c['worst_sd']:.2f} sd (concealed)"
        )
    return (
        f"{case}: conventional friction {c['conventional_friction']:.3f} matches the mean "
        f"onset {c['mean_onset_deg']:.2f}° (concealed)"
    )


@click.command("synth")
@click.argument("case", required=False)
@click.option("--list", "list_cases", is_flag=True, help="List the synthetic cases.")
@click.option(
    "--out",
    type=click.Path(file_okay=False, path_type=Path),
    default=None,
    help="Folder for the case [default: potatodem-results/synth/<case>-<seed>]: the dataset "
    "goes to its dataset/ folder, the answer key to answer.json.",
)
@click.option("--seed", type=int, default=0, show_default=True, help="Noise and specimen seed.")
@click.option(
    "--dataset",
    "source",
    default="dutch15",
    show_default=True,
    help="Dataset the synthetic one is made from (material card, specimen).",
)
@options.preset_option
@options.campaign_options
@options.json_option(help="Print the answer key and dataset folder as JSON.")
def synth_command(case, list_cases, out, seed, source, preset, runs, workers, quiet, as_json):
    """Write a synthetic dataset for CASE from LIGGGHTS runs with one hidden effect
    (or none), with its answer key beside it."""
    from potatodem.datasets import load_dataset
    from potatodem.diagnosis import drop_model, guide_diag, hopper_diag, incline_diag, synth
    from potatodem.presets import get_preset
    from potatodem.workflows import repose_synth

    if list_cases:
        cases = [{"case": key, "description": synth.describe(c)} for key, c in synth.CASES.items()]
        cases += [
            {"case": key, "description": repose_synth.describe(c)}
            for key, c in repose_synth.BULK_CASES.items()
        ]
        text = "\n".join(row["description"] for row in cases)
        options.emit(cases, as_json, lambda _: text, sort_keys=False)
        return
    if case is None:
        raise click.UsageError("give a CASE (potatodem synth --list shows them)")
    base = load_dataset(source)
    folder = out if out is not None else Path("potatodem-results") / "synth" / f"{case}-{seed}"
    if case in repose_synth.BULK_CASES:
        bulk = repose_synth.BULK_CASES[case]
        dataset_dir, answer = repose_synth.generate_bulk(
            bulk,
            base,
            get_preset(preset),
            options.run_store(runs),
            folder,
            seed,
            workers=workers,
            report=options.reporter(quiet),
        )
        truth = ", ".join(f"{k} {v:g}" for k, v in bulk.truth.items())
        options.emit(
            {"dataset": str(dataset_dir), "answer": answer},
            as_json,
            lambda _: (
                f"{case}: {bulk.piles} heaps at {truth} written to {dataset_dir} "
                f"(answer key {Path(folder) / 'answer.json'})"
            ),
            default=str,
        )
        return
    spec = synth.get_case(case)
    rig_class = {
        "drop": drop_model.DropRig,
        "guide": guide_diag.GuideRigDiag,
        "incline": incline_diag.InclineRigDiag,
        "hopper": hopper_diag.HopperRigDiag,
    }[spec.test]
    rig = rig_class(
        base, get_preset(preset), options.run_store(runs), workers, options.reporter(quiet)
    )
    dataset_dir, answer = synth.generate(spec, rig, folder, seed, options.reporter(quiet))
    record = {"dataset": str(dataset_dir), "answer": answer}
    options.emit(
        record, as_json, lambda _: _synth_text(case, spec.test, answer, dataset_dir), default=str
    )
