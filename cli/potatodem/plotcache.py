"""A calibration's plot drawn once per content: the PNG kept in the cache, keyed by what it shows.

Drawing a calibration's plot costs more than a second (importing matplotlib, rendering),
as much as a dozen short LIGGGHTS runs. The picture is a fixed function of the result's
parts it shows, of ``potatodem/plots.py`` and of the matplotlib version, so it is kept
under ``cache_dir()/plots/`` by the digest of those and copied on a rerun that shows the
same numbers. The plot function gets only the named parts: a part it reads and the key
does not hold is a ``KeyError``, never a stale picture.
"""

from __future__ import annotations

import hashlib
import importlib.metadata
import importlib.util
import json
import os
import shutil
import tempfile
from collections.abc import Callable
from pathlib import Path

VERSION = "plot-cache/1"


def _source_digest() -> str:
    origin = importlib.util.find_spec("potatodem.plots").origin
    return hashlib.sha256(Path(origin).read_bytes()).hexdigest()


def plot_key(name: str, payload: dict) -> str:
    """Digest of the plot ``name`` of ``payload`` with this plotting code and matplotlib."""
    text = json.dumps(
        [
            VERSION,
            name,
            _source_digest(),
            importlib.metadata.version("matplotlib"),
            payload,
        ],
        sort_keys=True,
        default=str,
    )
    return hashlib.sha256(text.encode()).hexdigest()[:24]


def _copy_atomic(source: Path, target: Path) -> None:
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.", suffix=".png")
    os.close(fd)
    try:
        shutil.copyfile(source, tmp)
        os.replace(tmp, target)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def cached_plot(
    name: str,
    result: dict,
    parts: tuple[str, ...],
    path: Path,
    draw: Callable[[dict, Path], None],
) -> bool:
    """Write the plot ``name`` of ``result``'s ``parts`` to ``path``; True when it came
    from the cache. ``draw(payload, path)`` draws it (atomically) on a miss."""
    from potatodem.shapes.build import cache_dir

    path = Path(path)
    payload = {part: result[part] for part in parts if part in result}
    stored = cache_dir() / "plots" / f"{plot_key(name, payload)}.png"
    if stored.is_file():
        _copy_atomic(stored, path)
        return True
    path.parent.mkdir(parents=True, exist_ok=True)
    draw(payload, path)
    try:
        _copy_atomic(path, stored)
    except OSError:  # a read-only cache: draw every time
        pass
    return False
