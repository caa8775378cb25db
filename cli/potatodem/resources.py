"""Where the package's data lives: templates, meshes and bundled datasets.

An installed wheel carries them inside the package; a source checkout (editable
install, tests) keeps them at the repository's top level.
"""

from __future__ import annotations

from pathlib import Path

PACKAGE_DIR = Path(__file__).resolve().parent


def data_dir(name: str) -> Path:
    """Directory ``name`` (``templates``, ``meshes``, ``calibrations``) of this install."""
    for candidate in (PACKAGE_DIR / name, PACKAGE_DIR.parents[1] / name):
        if candidate.is_dir():
            return candidate
    raise FileNotFoundError(f"potatodem data folder '{name}' is missing from this install")


def templates_dir() -> Path:
    return data_dir("templates")


def meshes_dir() -> Path:
    return data_dir("meshes")


def calibrations_dir() -> Path:
    return data_dir("calibrations")
