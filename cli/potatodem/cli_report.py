"""``potatodem report``: one self-contained HTML file of a calibration folder.

Registered by :mod:`potatodem.cli`.
"""

from __future__ import annotations

from pathlib import Path

import click

from potatodem.cli import main


@click.command("report")
@click.argument("calibration_dir", type=click.Path(path_type=Path))
@click.option(
    "--out",
    type=click.Path(path_type=Path),
    default=None,
    help="The HTML file to write [default: CALIBRATION_DIR/report.html].",
)
def report_command(calibration_dir, out):
    """One HTML file of CALIBRATION_DIR (e.g. potatodem-results/dutch15), in the order of the
    workflow: dataset, particle models, calibrations, validation, diagnosis, material card and
    provenance. Images are embedded: the file opens offline, without JavaScript. Stages not
    run yet are shown with the command that runs them."""
    from potatodem.report import write_report

    path = write_report(calibration_dir, out)
    click.echo(str(path))


def register() -> None:
    """Add ``report`` to the ``main`` group."""
    if "report" not in main.commands:
        main.add_command(report_command)
