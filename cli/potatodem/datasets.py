"""Load and validate a dataset directory: ``dataset.toml`` plus one CSV recording per test.

A dataset directory holds ``dataset.toml`` (material values, geometry, which recordings exist,
units in the key names) and CSV files under ``recordings/`` (units in the column names). A
recording comes in one of two grains:

- ``"summary"``: one row per condition with ``<observable>_mean``, ``<observable>_sd`` and ``n``;
- ``"replicate"``: one row per trial with the bare ``<observable>`` column (no ``_mean`` column).

Columns listed in ``optional_columns`` of the test's ``[tests.<test>]`` table may have empty
cells (a measurement made on a few rows only, e.g. water displacement on 10 of 100 tubers).

Every key of ``dataset.toml`` is checked against :mod:`potatodem.schema` (unknown keys, wrong
types, values out of range), and every recording against what a measurement can be (heights
above the plate, a rebound below its release, onset angles within 0-90 degrees).

Every problem found is a :class:`DatasetError` naming the file, the 1-based line in that file
(comment and header lines counted, so the user can open the file there) and the column or key.
What is possible but suspect (pendulum rises above what momentum allows) is a warning, kept in
:attr:`Dataset.warnings`.

Length: loading a dataset and every recording's checks, each refusal naming its file,
row and field.
"""

from __future__ import annotations

import copy
import csv
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from potatodem import resources, schema
from potatodem.errors import DatasetError
from potatodem.shapes.library import SUBTYPES

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib

DATASET_FILE = "dataset.toml"

# Used in file names and LIGGGHTS decks, so nothing that a shell or a deck could misread.
DATASET_NAME_PATTERN = re.compile(r"[A-Za-z0-9_-]+")

# Columns holding text; every other CSV column must be numeric. Names ending in "_id" are text too.
TEXT_COLUMNS = frozenset(
    {"mode", "test", "face", "face_down", "subtype", "specimen", "trial_id", "notes"}
)
TEXT_COLUMN_SUFFIX = "_id"

# Integer CSV columns and their smallest allowed value.
INTEGER_COLUMNS = {"n": 1, "count": 0, "tubers": 1, "cut_faces": 0}  # 0: a whole tuber

SD_SUFFIX = "_sd"
MEAN_SUFFIX = "_mean"

TEMPLATE_STATUS = "template"
RECORDING_STATUSES = frozenset({"measured", TEMPLATE_STATUS})

_MISSING = ...


def bundled_root() -> Path:
    """Directory of the bundled datasets: inside the installed package, else the repository's."""
    return resources.data_dir("calibrations")


def bundled_dataset_names() -> list[str]:
    """Names of the bundled datasets (sub-directories holding a ``dataset.toml``)."""
    root = bundled_root()
    if not root.is_dir():
        return []
    return sorted(p.name for p in root.iterdir() if (p / DATASET_FILE).is_file())


# --------------------------------------------------------------------------- recordings


@dataclass(frozen=True, eq=False)
class Recording:
    """One test's measured table, as read: units in the column names, empty cells as NaN."""

    test: str
    path: Path
    table: pd.DataFrame
    grain: str  # "replicate" | "summary"
    notes: list[str]
    header_line: int | None = None  # 1-based line of the header in the file
    row_lines: tuple[int, ...] = ()  # 1-based line in the file of each table row, in order

    def summary(self, conditions: list[str], observables: list[str]) -> pd.DataFrame:
        """Mean, sample sd (ddof=1) and n of each observable per condition.

        Columns: ``conditions...``, then ``<obs>_mean``, ``<obs>_sd`` for each observable (bare
        names such as ``"rebound_height_mm"``), then ``n``. Replicate rows are grouped by the
        condition columns (in order of first appearance); a summary table is returned as it is,
        restricted to those columns. A single replicate gives sd NaN (unknown).
        """
        conditions = list(conditions)
        observables = list(observables)
        for column in conditions:
            self._require_column(column)
        out_columns = list(conditions)
        for obs in observables:
            out_columns += [obs + MEAN_SUFFIX, obs + SD_SUFFIX]
        out_columns.append("n")

        if self.grain == "summary":
            for obs in observables:
                self._require_column(obs + MEAN_SUFFIX)
                self._require_column(obs + SD_SUFFIX)
            self._require_column("n")
            return self.table[out_columns].reset_index(drop=True)

        for obs in observables:
            self._require_column(obs)
        if conditions:
            groups = self.table.groupby(conditions, sort=False, dropna=False)
            stats = {}
            for obs in observables:
                stats[obs + MEAN_SUFFIX] = groups[obs].mean()
                stats[obs + SD_SUFFIX] = groups[obs].std(ddof=1)
            stats["n"] = groups.size()
            result = pd.DataFrame(stats).reset_index()
        else:
            row: dict[str, Any] = {}
            for obs in observables:
                row[obs + MEAN_SUFFIX] = self.table[obs].mean()
                row[obs + SD_SUFFIX] = self.table[obs].std(ddof=1)
            row["n"] = len(self.table)
            result = pd.DataFrame([row])
        result["n"] = result["n"].astype("int64")
        return result[out_columns]

    def _require_column(self, column: str) -> None:
        if column not in self.table.columns:
            raise DatasetError(
                self.path,
                f"no such column in this {self.grain} recording "
                f"(has: {', '.join(self.table.columns)})",
                column=column,
            )


def _is_text_column(name: str) -> bool:
    return name in TEXT_COLUMNS or name.endswith(TEXT_COLUMN_SUFFIX)


_NUMBER = re.compile(r"[+-]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?")
_NON_FINITE = re.compile(r"[+-]?(?:nan|inf|infinity)", re.IGNORECASE)


def _parse_number(path: Path, cell: str, line: int, column: str) -> float:
    if _NUMBER.fullmatch(cell):
        value = float(cell)
        if math.isfinite(value):
            return value
    if _NON_FINITE.fullmatch(cell) or _NUMBER.fullmatch(cell):
        raise DatasetError(path, f"value {cell!r} is not a finite number", line, column)
    raise DatasetError(path, f"value {cell!r} is not a number", line, column)


def read_recording(path: Path, test: str, template: bool = False, optional_columns=()) -> Recording:
    """Read and validate one CSV recording (see the module docstring for the rules).

    ``template`` allows empty value cells anywhere (a table awaiting measurements); otherwise
    only ``_sd`` cells and cells of ``optional_columns`` may be empty (spread unknown, or not
    measured on that row). Empty numeric cells become NaN.
    """
    optional_columns = frozenset(optional_columns)
    try:
        text = path.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError as exc:
        raise DatasetError(path, f"not UTF-8 text ({exc.reason})") from None
    except OSError as exc:
        raise DatasetError(path, f"cannot read: {exc.strerror}") from None

    notes: list[str] = []
    header: list[str] | None = None
    header_line = 0
    rows: list[tuple[int, list[str]]] = []
    # One physical line at a time, so every row keeps its true line number.
    for line_number, raw in enumerate(text.splitlines(), start=1):
        stripped = raw.strip()
        if not stripped:
            continue
        if stripped.startswith("#"):
            note = stripped.lstrip("#").strip()
            if note:
                notes.append(note)
            continue
        fields = [cell.strip() for cell in next(csv.reader([raw]))]
        if header is None:
            header, header_line = fields, line_number
        else:
            rows.append((line_number, fields))

    if header is None:
        raise DatasetError(path, "no header line (only comments or blank lines)")
    _check_header(path, header, header_line)
    if not rows:
        raise DatasetError(path, "no data rows after the header", header_line)

    columns: dict[str, list[Any]] = {name: [] for name in header}
    for line_number, fields in rows:
        if len(fields) < len(header):
            missing = header[len(fields)]
            raise DatasetError(
                path,
                f"row has {len(fields)} fields but the header has {len(header)}",
                line_number,
                missing,
            )
        if len(fields) > len(header):
            raise DatasetError(
                path,
                f"row has {len(fields)} fields but the header has {len(header)} "
                f"(extra after column '{header[-1]}')",
                line_number,
            )
        for name, cell in zip(header, fields, strict=True):
            may_be_empty = template or name in optional_columns
            columns[name].append(_parse_cell(path, name, cell, line_number, may_be_empty))

    table = pd.DataFrame(
        {name: _column_array(name, values) for name, values in columns.items()}, columns=header
    )
    has_mean = any(name.endswith(MEAN_SUFFIX) for name in header)
    row_lines = tuple(line_number for line_number, _ in rows)
    _check_declared_columns(path, test, header, header_line)
    _check_physics(path, test, table, row_lines)
    return Recording(
        test=test,
        path=path,
        table=table,
        grain="summary" if has_mean else "replicate",
        notes=notes,
        header_line=header_line,
        row_lines=row_lines,
    )


def _check_declared_columns(path: Path, test: str, header: list[str], line: int) -> None:
    """Refuse a column the test does not read, where the test declares its columns
    (:data:`schema.RECORDING_COLUMNS`): nothing a recording holds is silently left out."""
    declared = schema.RECORDING_COLUMNS.get(test)
    if declared is None:
        return
    allowed = {"n"}
    for base in declared:
        allowed |= {base, base + MEAN_SUFFIX, base + SD_SUFFIX}
    for name in header:
        if name not in allowed:
            raise DatasetError(
                path,
                f"the {test} test reads no such column (its columns: "
                f"{', '.join(declared)}, each bare or as _mean and _sd, and n)",
                line,
                name,
            )


HEIGHT_SUFFIX = "_height_mm"  # above the plate: > 0 (a rebound may be 0)
RISE_SUFFIX = "_rise_mm"  # a pendulum rise: >= 0
ANGLE_SUFFIX = "_deg"  # of a tilting-plane recording: an onset within 0-90 degrees


def _value_base(name: str) -> str | None:
    """The observable of a value column (bare or ``_mean``); None for sd and text columns."""
    if name.endswith(SD_SUFFIX) or _is_text_column(name):
        return None
    return name[: -len(MEAN_SUFFIX)] if name.endswith(MEAN_SUFFIX) else name


def _check_physics(path: Path, test: str, table: pd.DataFrame, row_lines) -> None:
    """Refuse what no measurement can be: a height at or below the plate, a negative rise,
    a rebound above its release, a tilting-plane angle outside 0-90 degrees."""

    def values(column):
        for i, value in enumerate(table[column]):
            if isinstance(value, float) and math.isnan(value):
                continue
            yield row_lines[i], float(value)

    for name in table.columns:
        base = _value_base(name)
        if base is None:
            continue
        if base.endswith(HEIGHT_SUFFIX):
            rebound = base.startswith("rebound")
            for line, value in values(name):
                if value < 0 or (value == 0 and not rebound):
                    what = "negative" if value < 0 else "zero"
                    raise DatasetError(
                        path,
                        f"height {value:g} mm is {what}: heights are above the plate",
                        line,
                        name,
                    )
        elif base.endswith(RISE_SUFFIX):
            for line, value in values(name):
                if value < 0:
                    raise DatasetError(path, f"rise {value:g} mm is negative", line, name)
        elif base.endswith(ANGLE_SUFFIX) and test.startswith("incline"):
            for line, value in values(name):
                if not 0.0 <= value <= 90.0:
                    raise DatasetError(
                        path,
                        f"angle {value:g} deg is outside 0-90 deg (a tilting plane's onset)",
                        line,
                        name,
                    )
    release = "release" + HEIGHT_SUFFIX
    if release not in table.columns:
        return
    for name in ("rebound" + HEIGHT_SUFFIX, "rebound" + HEIGHT_SUFFIX + MEAN_SUFFIX):
        if name not in table.columns:
            continue
        for i, (h0, hb) in enumerate(zip(table[release], table[name], strict=True)):
            if float(hb) > float(h0):
                raise DatasetError(
                    path,
                    f"rebound {float(hb):g} mm is above its release height {float(h0):g} mm "
                    "(a restitution above 1)",
                    row_lines[i],
                    name,
                )


def _recording_warnings(recordings: dict[str, Recording]) -> list[str]:
    """Possible but suspect recordings, one line each."""
    warnings = []
    rec = recordings.get("pendulum")
    if rec is not None:
        warnings += _pendulum_warnings(rec)
    return warnings


def _pendulum_warnings(rec: Recording) -> list[str]:
    """Rises that break momentum for two equal frictionless spheres: with any restitution,
    the striker keeps (1 - e)/2 and the target takes (1 + e)/2 of the impact speed, so
    sqrt(H1) + sqrt(H2) = sqrt(H0) at most (means per release height)."""
    table = rec.table
    grain_suffix = MEAN_SUFFIX if rec.grain == "summary" else ""
    columns = ["release_height_mm", "h1_rise_mm" + grain_suffix, "h2_rise_mm" + grain_suffix]
    if not all(c in table.columns for c in columns):
        return []
    h0, h1, h2 = columns
    out = []
    for release, group in table.groupby(h0, sort=False):
        m1, m2 = float(group[h1].mean()), float(group[h2].mean())
        if not (math.isfinite(m1) and math.isfinite(m2)):
            continue
        total, limit = math.sqrt(m1) + math.sqrt(m2), math.sqrt(float(release))
        if total > limit * (1 + 1e-9):
            line = rec.row_lines[int(group.index[0])] if rec.row_lines else None
            message = (
                f"rises at {float(release):g} mm break momentum for two equal frictionless "
                f"spheres: sqrt(H1) + sqrt(H2) = {total:.3f} > sqrt(H0) = {limit:.3f} "
                f"(H1 {m1:g} mm, H2 {m2:g} mm: unequal masses?)"
            )
            out.append(str(DatasetError(rec.path, message, line, h2)))
    return out


def _check_header(path: Path, header: list[str], line: int) -> None:
    seen: set[str] = set()
    for index, name in enumerate(header, start=1):
        if not name:
            raise DatasetError(path, f"header field {index} is empty", line)
        if name in seen:
            raise DatasetError(path, "duplicate column name in the header", line, name)
        seen.add(name)
    for name in header:
        if name.endswith(MEAN_SUFFIX):
            partner = name[: -len(MEAN_SUFFIX)] + SD_SUFFIX
            if partner not in seen:
                raise DatasetError(path, f"summary column has no '{partner}' column", line, name)
        elif name.endswith(SD_SUFFIX):
            partner = name[: -len(SD_SUFFIX)] + MEAN_SUFFIX
            if partner not in seen:
                raise DatasetError(path, f"sd column has no '{partner}' column", line, name)
    if any(name.endswith(MEAN_SUFFIX) for name in header) and "n" not in seen:
        raise DatasetError(path, "a summary recording needs an 'n' column (replicates)", line)


def _parse_cell(path: Path, name: str, cell: str, line: int, may_be_empty: bool) -> Any:
    if _is_text_column(name):
        return cell
    if not cell:
        if name.endswith(SD_SUFFIX) or may_be_empty:
            return math.nan
        raise DatasetError(
            path,
            "empty cell; only '_sd' cells may be empty (unknown spread), cells of a column "
            "listed in the test's optional_columns, "
            'or any value cell in a recording with status = "template"',
            line,
            name,
        )
    value = _parse_number(path, cell, line, name)
    if name.endswith(SD_SUFFIX) and value < 0:
        raise DatasetError(path, f"standard deviation {cell} is negative", line, name)
    if name in INTEGER_COLUMNS:
        lowest = INTEGER_COLUMNS[name]
        if value != int(value):
            raise DatasetError(path, f"{name} must be a whole number, got {cell}", line, name)
        if value < lowest:
            raise DatasetError(path, f"{name} must be >= {lowest}, got {cell}", line, name)
    return value


def _column_array(name: str, values: list[Any]) -> np.ndarray:
    if _is_text_column(name):
        return np.array(values, dtype=object)
    array = np.array(values, dtype=float)
    if name in INTEGER_COLUMNS and not np.isnan(array).any():
        return array.astype("int64")
    return array


# --------------------------------------------------------------------------- dataset.toml

_KEY_PART = r'(?:[A-Za-z0-9_-]+|"(?:[^"\\]|\\.)*"|\'[^\']*\')'
_DOTTED_KEY = rf"{_KEY_PART}(?:\s*\.\s*{_KEY_PART})*"
_TABLE_LINE = re.compile(rf"\s*\[\[?\s*({_DOTTED_KEY})\s*\]\]?")
_KEY_LINE = re.compile(rf"\s*({_DOTTED_KEY})\s*=")
_TOML_POSITION = re.compile(r"\s*\(at line (\d+), column (\d+)\)\s*$")


def _split_dotted_key(text: str) -> tuple[str, ...]:
    parts = re.findall(_KEY_PART, text)
    return tuple(part[1:-1] if part[:1] in "\"'" else part for part in parts)


def _toml_key_lines(text: str) -> dict[tuple[str, ...], int]:
    """Line number (1-based) of every table header and key in a TOML text, by key path.

    Good enough for error messages: keys inside inline tables map to nothing, and their
    lookups fall back to the enclosing key.
    """
    lines: dict[tuple[str, ...], int] = {}
    table: tuple[str, ...] = ()
    in_multiline: str | None = None
    for number, raw in enumerate(text.splitlines(), start=1):
        if in_multiline:
            if raw.count(in_multiline) % 2 == 1:
                in_multiline = None
            continue
        header = _TABLE_LINE.match(raw)
        if header:
            table = _split_dotted_key(header.group(1))
            lines.setdefault(table, number)
            continue
        key = _KEY_LINE.match(raw)
        if not key:
            continue
        lines.setdefault(table + _split_dotted_key(key.group(1)), number)
        rest = raw[key.end() :]
        for quote in ('"""', "'''"):
            if rest.count(quote) % 2 == 1:
                in_multiline = quote
                break
    return lines


@dataclass(frozen=True, eq=False)
class Dataset:
    """A loaded, validated dataset directory."""

    name: str
    root: Path
    config: dict
    recordings: dict[str, Recording]
    assumptions: dict[str, str]
    key_lines: dict[tuple[str, ...], int] = field(default_factory=dict, repr=False)
    warnings: list[str] = field(default_factory=list)  # one line each: possible but suspect

    @property
    def toml_path(self) -> Path:
        return self.root / DATASET_FILE

    def get(self, dotted: str, default: Any = _MISSING) -> Any:
        """The ``dataset.toml`` value at ``dotted`` (e.g. ``"material.potato.density_kg_m3"``).

        ``dotted`` must be a key of :mod:`potatodem.schema` (else a :class:`PotatodemError`: a
        programming error). A missing key gives ``default`` when one is passed, else the
        schema's default, else a :class:`DatasetError` naming the file and key.
        """
        key = schema.entry(dotted)
        found, value = _lookup(self.config, tuple(dotted.split(".")))
        if found:
            return value
        if default is not _MISSING:
            return default
        if key.has_default:
            return copy.deepcopy(key.default)
        raise DatasetError(
            self.toml_path,
            f"missing required key '{dotted}'",
            _nearest_line(self.key_lines, tuple(dotted.split("."))),
        )

    def line_of(self, dotted: str) -> int | None:
        """The line of ``dataset.toml`` holding ``dotted`` (or the nearest table holding it)."""
        return _nearest_line(self.key_lines, tuple(dotted.split(".")))

    def is_assumed(self, dotted: str) -> bool:
        """Whether the value at ``dotted`` (or a table holding it) is listed in [assumptions]."""
        parts = dotted.split(".")
        return any(".".join(parts[:k]) in self.assumptions for k in range(1, len(parts) + 1))

    def recording(self, test: str) -> Recording:
        """The recording of ``test`` (a key of ``[tests]``)."""
        if test not in self.recordings:
            names = ", ".join(sorted(self.recordings)) or "none"
            raise DatasetError(
                self.toml_path,
                f"dataset '{self.name}' has no recording for test '{test}' (has: {names})",
                _nearest_line(self.key_lines, ("tests", test)),
            )
        return self.recordings[test]


def _lookup(config: dict, path: tuple[str, ...]) -> tuple[bool, Any]:
    node: Any = config
    for part in path:
        if not isinstance(node, dict) or part not in node:
            return False, None
        node = node[part]
    return True, node


def _nearest_line(key_lines: dict[tuple[str, ...], int], path: tuple[str, ...]) -> int | None:
    for k in range(len(path), 0, -1):
        if path[:k] in key_lines:
            return key_lines[path[:k]]
    return None


def resolve_dataset_path(name_or_path: str | Path) -> Path:
    """The directory of a dataset given as a directory path or a bundled dataset name."""
    candidate = Path(name_or_path)
    if candidate.is_dir() and (candidate / DATASET_FILE).is_file():
        return candidate
    text = str(name_or_path)
    if DATASET_NAME_PATTERN.fullmatch(text) and text in bundled_dataset_names():
        return bundled_root() / text
    if candidate.is_dir():
        return candidate  # loading will say that dataset.toml is missing
    names = ", ".join(bundled_dataset_names()) or "none found"
    raise DatasetError(
        name_or_path,
        f"no such dataset directory, nor a bundled dataset name (bundled: {names})",
    )


def load_dataset(name_or_path: str | Path) -> Dataset:
    """Load and validate a dataset given as a directory or bundled name (see
    :func:`resolve_dataset_path`); any problem is a :class:`DatasetError`."""
    root = resolve_dataset_path(name_or_path)
    toml_path = root / DATASET_FILE
    config, key_lines = _read_toml(toml_path)

    def fail(message: str, path: tuple[str, ...]) -> DatasetError:
        return DatasetError(toml_path, message, _nearest_line(key_lines, path))

    name = _check_dataset_table(config, fail)
    _check_keys(config, (), fail)
    _check_ranges(config, fail)
    _check_faces(config, fail)
    _check_surfaces(config, fail)
    assumptions = _check_assumptions(config, fail)
    recordings = _load_recordings(root, config, fail)
    return Dataset(
        name=name,
        root=root,
        config=config,
        recordings=recordings,
        assumptions=assumptions,
        key_lines=key_lines,
        warnings=_recording_warnings(recordings),
    )


def _read_toml(toml_path: Path) -> tuple[dict, dict[tuple[str, ...], int]]:
    if not toml_path.is_file():
        raise DatasetError(toml_path, "not found: a dataset directory needs a dataset.toml")
    try:
        text = toml_path.read_bytes().decode("utf-8")
    except UnicodeDecodeError as exc:
        raise DatasetError(toml_path, f"not UTF-8 text ({exc.reason})") from None
    try:
        config = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        message = str(exc)
        position = _TOML_POSITION.search(message)
        if position is None:
            # "(at end of document)": the last line is where the user must look.
            last_line = max(len(text.splitlines()), 1)
            reason = message.replace("(at end of document)", "").strip()
            raise DatasetError(
                toml_path, f"TOML syntax error at end of file: {reason}", last_line
            ) from None
        reason = message[: position.start()]
        raise DatasetError(
            toml_path,
            f"TOML syntax error at character {position.group(2)}: {reason}",
            int(position.group(1)),
        ) from None
    return config, _toml_key_lines(text)


def _check_dataset_table(config: dict, fail) -> str:
    table = config.get("dataset")
    if not isinstance(table, dict):
        raise fail('missing [dataset] table (with at least name = "...")', ("dataset",))
    if "name" not in table:
        raise fail("missing required key 'dataset.name'", ("dataset", "name"))
    name = table["name"]
    if not isinstance(name, str) or not DATASET_NAME_PATTERN.fullmatch(name):
        raise fail(
            f"dataset.name {name!r} must be letters, digits, '_' or '-' only "
            "(it is used in file names and LIGGGHTS decks)",
            ("dataset", "name"),
        )
    return name


def _check_keys(node: dict, path: tuple[str, ...], fail) -> None:
    """Every key of the table ``node`` (at ``path``) against :mod:`potatodem.schema`."""
    for name, value in node.items():
        parts = path + (name,)
        dotted = ".".join(parts)
        key = schema.find(parts)
        if key is None:
            hint = schema.suggest(parts)
            raise fail(
                f"unknown key '{dotted}'" + (f" (did you mean '{hint}'?)" if hint else ""),
                parts,
            )
        why = key.check(value)
        if why:
            raise fail(f"{dotted} {why}", parts)
        if key.type == schema.TABLE and parts[0] != "assumptions":
            _check_keys(value, parts, fail)


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _check_ranges(config: dict, fail, node: Any = None, path: tuple[str, ...] = ()) -> None:
    """A value beside its range (density_kg_m3 beside density_range_kg_m3) must lie in it."""
    node = config if node is None else node
    for name, value in node.items():
        parts = path + (name,)
        if isinstance(value, dict):
            if parts[0] != "assumptions":
                _check_ranges(config, fail, value, parts)
            continue
        if "_range" not in name or not isinstance(value, list) or len(value) != 2:
            continue
        sibling = parts[:-1] + (name.replace("_range", "", 1),)
        found, centre = _lookup(config, sibling)
        if found and _is_number(centre) and not value[0] <= centre <= value[1]:
            raise fail(
                f"{'.'.join(sibling)} = {centre!r} lies outside {'.'.join(parts)} = {value!r}",
                sibling,
            )
    if not path:
        window = _lookup(config, ("tests", "incline", "settle_window_s"))
        limit = _lookup(config, ("tests", "incline", "settle_max_s"))
        if window[0] and limit[0] and limit[1] < window[1]:
            raise fail(
                f"tests.incline.settle_max_s = {limit[1]!r} is shorter than "
                f"tests.incline.settle_window_s = {window[1]!r}",
                ("tests", "incline", "settle_max_s"),
            )


def _check_faces(config: dict, fail) -> None:
    """A face_down of cut2 or cut3 needs a specimen with that many cuts."""
    tests = config.get("tests", {})
    for test in ("drop", "incline"):
        table = tests.get(test, {})
        face = table.get("face_down")
        specimen = table.get("specimen")
        if face is None or specimen not in SUBTYPES:
            continue
        faces = schema.faces_of(specimen)
        if face not in faces:
            cuts = SUBTYPES[specimen][0]
            raise fail(
                f"tests.{test}.face_down = {face!r}: the specimen {specimen} has {cuts} "
                f"cut{'s' if cuts != 1 else ''}; allowed: {', '.join(faces)}",
                ("tests", test, "face_down"),
            )


# the tests whose rigs are made of a surface, and the key that names it
SURFACE_KEYS = {
    "drop": "surface",
    "incline": "surface",
    "repose": "surface",
    "hopper": "surface",
    "pendulum": "guide_material",
}
_CONTACT_SURFACE = re.compile(r"potato_(\w+?)_(restitution|friction|rolling_friction)")


def _check_surfaces(config: dict, fail) -> None:
    """The contact surfaces are the [material.<surface>] tables other than potato: at least
    one; each named by a test or a contact key must have its table, and a dataset with
    several must say which one each of its tests uses."""
    materials = config.get("material", {})
    surfaces = [name for name in materials if name != "potato"]
    if "flesh" in surfaces:
        raise fail(
            "[material.flesh] is no surface: the cut-face spheres (atom type flesh) follow "
            "[material.potato]",
            ("material", "flesh"),
        )
    for name in surfaces:
        if not DATASET_NAME_PATTERN.fullmatch(name) or "-" in name:
            raise fail(
                f"surface name {name!r} must be letters, digits or '_' (it names atom types "
                "and contact keys)",
                ("material", name),
            )
    if not surfaces and "material" in config:
        raise fail(
            "no contact surface: add a [material.<surface>] table (e.g. [material.steel]) with "
            "youngs_modulus_pa and poisson_ratio",
            ("material",),
        )
    for key in config.get("contact", {}):
        found = _CONTACT_SURFACE.fullmatch(key)
        if found and found.group(1) != "potato" and found.group(1) not in surfaces:
            raise fail(
                f"contact.{key} names surface '{found.group(1)}', which has no "
                f"[material.{found.group(1)}] table (surfaces: {', '.join(surfaces)})",
                ("contact", key),
            )
    tests = config.get("tests", {})
    for test, field_name in SURFACE_KEYS.items():
        table = tests.get(test)
        if not isinstance(table, dict):
            continue
        named = table.get(field_name)
        where = ("tests", test, field_name)
        if named is None and len(surfaces) > 1:
            raise fail(
                f"tests.{test}.{field_name} is missing: the dataset has {len(surfaces)} "
                f"surfaces ({', '.join(surfaces)}); name the one the {test} test uses",
                ("tests", test),
            )
        if named is not None and named not in surfaces:
            raise fail(
                f"tests.{test}.{field_name} = {named!r} names a surface with no "
                f"[material.{named}] table (surfaces: {', '.join(surfaces) or 'none'})",
                where,
            )


def _check_assumptions(config: dict, fail) -> dict[str, str]:
    table = config.get("assumptions", {})
    if not isinstance(table, dict):
        raise fail('[assumptions] must be a table of "dotted.key" = "reason"', ("assumptions",))
    for dotted, reason in table.items():
        where = ("assumptions", dotted)
        if not isinstance(reason, str) or not reason.strip():
            raise fail(f"assumption '{dotted}' needs a reason string", where)
        found, _ = _lookup(config, tuple(dotted.split(".")))
        if not found or dotted.split(".")[0] == "assumptions":
            raise fail(f"assumption '{dotted}' points at no value in dataset.toml", where)
    return dict(table)


def _load_recordings(root: Path, config: dict, fail) -> dict[str, Recording]:
    tests = config.get("tests", {})
    if not isinstance(tests, dict):
        raise fail("[tests] must be a table of [tests.<name>] tables", ("tests",))
    specimens = config.get("specimens", {})
    recordings: dict[str, Recording] = {}
    for test, table in tests.items():
        where = ("tests", test)
        if not isinstance(table, dict):
            raise fail(f"tests.{test} must be a table", where)
        status = table.get("status", "measured")
        if status not in RECORDING_STATUSES:
            raise fail(
                f"tests.{test}.status must be one of {sorted(RECORDING_STATUSES)}, got {status!r}",
                where + ("status",),
            )
        specimen = table.get("specimen")
        known = set(specimens) if isinstance(specimens, dict) else set()
        if specimen is not None and specimen not in known | set(SUBTYPES):
            raise fail(
                f"tests.{test}.specimen {specimen!r} is neither a cut-tuber subtype "
                f"({', '.join(SUBTYPES)}) nor a [specimens.*] table",
                where,
            )
        if "recording" not in table:
            continue
        relative = table["recording"]
        where = where + ("recording",)
        if not isinstance(relative, str) or not relative:
            raise fail(f"tests.{test}.recording must be a relative file path", where)
        path = root / relative
        if Path(relative).is_absolute() or not path.resolve().is_relative_to(root.resolve()):
            raise fail(f"tests.{test}.recording {relative!r} must lie inside the dataset", where)
        if not path.is_file():
            raise fail(f"tests.{test}.recording file not found: {path}", where)
        optional = table.get("optional_columns", [])
        if not isinstance(optional, list) or not all(isinstance(c, str) for c in optional):
            raise fail(
                f"tests.{test}.optional_columns must be a list of column names",
                ("tests", test, "optional_columns"),
            )
        recordings[test] = read_recording(
            path, test, template=status == TEMPLATE_STATUS, optional_columns=optional
        )
    return recordings
