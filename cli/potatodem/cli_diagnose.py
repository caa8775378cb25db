"""``potatodem diagnose``: which omitted effects could explain what the calibration misses.

Registered by :mod:`potatodem.cli`. This version lists the catalogue of candidate effects
(``--list-effects``); the diagnosis runs on a dataset are not available yet.
"""

from __future__ import annotations

import click


@click.command("diagnose")
@click.argument("dataset", required=False)
@click.option(
    "--list-effects",
    is_flag=True,
    help="Print the catalogue of candidate omitted effects: id, the LIGGGHTS switch that adds "
    "each, its parameters with ranges, its residual signature.",
)
def diagnose_command(dataset, list_effects):
    """Diagnose a calibrated DATASET: which omitted effects could explain its residuals.

    This version prints the catalogue of candidate effects (--list-effects); the diagnosis
    runs on a dataset are not available yet."""
    from potatodem.diagnosis.catalogue import CATALOGUE, catalogue_text
    from potatodem.errors import PotatodemError

    if list_effects:
        click.echo(catalogue_text(), nl=False)
        return
    if dataset is None:
        raise click.UsageError("give a DATASET, or --list-effects for the catalogue")
    raise PotatodemError(
        f"diagnose: the diagnosis runs are not available in this version; "
        f"'potatodem diagnose --list-effects' lists the catalogue of {len(CATALOGUE)} "
        "candidate effects"
    )


def register() -> None:
    """Add ``diagnose`` to the ``main`` group."""
    from potatodem.cli import main

    if "diagnose" not in main.commands:
        main.add_command(diagnose_command)
