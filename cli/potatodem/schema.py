"""The one schema of ``dataset.toml``: every key, its type, unit, allowed values, default and
the stages that read it.

:func:`potatodem.datasets.load_dataset` checks every key of a dataset against :data:`KEYS`
(an unknown or misspelt key, a wrong type or a value out of range is one
:class:`~potatodem.errors.DatasetError` naming the file, line and key), and
:meth:`potatodem.datasets.Dataset.get` refuses a key that is not here (a programming error).
The dataset reference (docs/dataset.md) is :func:`markdown_reference`; ``python -m
potatodem.schema docs/dataset.md`` rewrites it there, between ``<!-- schema:begin -->`` and
``<!-- schema:end -->``.

A key's ``path`` is dotted; a part ``<name>`` stands for any name (a specimen, an assumed
key) and a part such as ``X[1-6]`` is a regular expression. ``readers`` are module names
under ``potatodem`` (``cli`` is ``potatodem check``, which prints the protocol values no
calculation uses); ``via`` is the source text a reader builds the key with when the key is
not written out whole (``f"tests.{TEST}.guide_{prop}"``).

Length: the schema is data: one entry per dataset.toml key (type, unit, allowed values,
default, the stages that read it).
"""

from __future__ import annotations

import difflib
import functools
import math
import re
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from potatodem.errors import PotatodemError
from potatodem.shapes.library import SUBTYPES


class _Sentinel:
    def __init__(self, name: str):
        self.name = name

    def __repr__(self) -> str:
        return self.name


REQUIRED = _Sentinel("REQUIRED")  # no default: the stages that read it refuse a dataset without
OPTIONAL = _Sentinel("OPTIONAL")  # no default: absent means "not given" (e.g. no trials file)

NUMBER = "number"
INTEGER = "integer"
STRING = "string"
BOOL = "bool"
PAIR = "list of 2 numbers"
NUMBERS = "list of numbers"
STRINGS = "list of strings"
TABLE = "table"
TYPES = (NUMBER, INTEGER, STRING, BOOL, PAIR, NUMBERS, STRINGS, TABLE)

# Faces a specimen can rest on at release: its skin, its largest cut face, or its K-th cut.
FACES = ("skin", "cut", "cut1", "cut2", "cut3")

# The tests a [tests.<test>] table may describe.
TESTS = ("drop", "pendulum", "incline", "repose", "specimen_classes", "specimens", "hopper")

# Markers of the generated block in docs/dataset.md.
BEGIN = "<!-- schema:begin -->"
END = "<!-- schema:end -->"


@dataclass(frozen=True)
class Key:
    """One ``dataset.toml`` key (or table)."""

    path: str
    type: str
    description: str
    readers: tuple[str, ...]
    unit: str = ""
    default: Any = OPTIONAL
    choices: tuple = ()
    range: str = ""  # "> 0", ">= 0", "[0, 100]", "(0, 1]", "[0, 0.5)"
    via: tuple[str, ...] = ()

    def __post_init__(self):
        if self.type not in TYPES:
            raise ValueError(f"{self.path}: unknown type {self.type!r}")
        if self.range:
            _range_predicate(self.range)  # raises on a malformed rule

    @property
    def parts(self) -> tuple[str, ...]:
        return tuple(self.path.split("."))

    @property
    def required(self) -> bool:
        return self.default is REQUIRED

    @property
    def has_default(self) -> bool:
        return self.default is not REQUIRED and self.default is not OPTIONAL

    def matches(self, parts: tuple[str, ...]) -> bool:
        own = self.parts
        return len(own) == len(parts) and all(
            _part_matches(p, q) for p, q in zip(own, parts, strict=True)
        )

    def check(self, value: Any) -> str | None:
        """Why ``value`` is not allowed here (a phrase after the key), or None when it is."""
        kind = self.type
        if kind == TABLE:
            return None if isinstance(value, dict) else f"must be a table, got {value!r}"
        if kind == STRING:
            if not isinstance(value, str):
                return f"must be a string, got {value!r}"
            if self.choices and value not in self.choices:
                allowed = ", ".join(repr(c) for c in self.choices)
                return f"must be one of {allowed}, got {value!r}"
            return None
        if kind == BOOL:
            return None if isinstance(value, bool) else f"must be true or false, got {value!r}"
        if kind == STRINGS:
            if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
                return f"must be a list of column names (strings), got {value!r}"
            return None
        if kind in (NUMBER, INTEGER):
            return self._check_number(value)
        # lists of numbers
        if not isinstance(value, list):
            return f"must be a list of numbers, got {value!r}"
        if not value:
            return "is an empty list; expected numbers"
        for item in value:
            why = self._check_number(item, in_list=True)
            if why:
                return why
        if kind == PAIR and (len(value) != 2 or value[0] > value[1]):
            return f"must be [low, high] with low <= high, got {value!r}"
        return None

    def _check_number(self, value: Any, in_list: bool = False) -> str | None:
        what = (
            "a list of numbers"
            if in_list
            else ("a whole number" if self.type == INTEGER else "a number")
        )
        if not _is_number(value):
            return f"must be {what}, got {value!r}"
        if not math.isfinite(value):
            return f"must be a finite number, got {value!r}"
        if self.type == INTEGER and value != int(value):
            return f"must be a whole number, got {value!r}"
        if self.range and not _range_predicate(self.range)(value):
            return f"must be {_range_text(self.range)}, got {value!r}"
        return None


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


_INTERVAL = re.compile(r"([\[(])\s*([-+0-9.e]+)\s*,\s*([-+0-9.e]+)\s*([\])])")
_BOUND = re.compile(r"(>=|>|<=|<)\s*([-+0-9.e]+)")


def _range_predicate(rule: str):
    interval = _INTERVAL.fullmatch(rule)
    if interval:
        lo_closed, lo, hi, hi_closed = interval.groups()
        low, high = float(lo), float(hi)
        return lambda v: (
            (v >= low if lo_closed == "[" else v > low)
            and (v <= high if hi_closed == "]" else v < high)
        )
    bound = _BOUND.fullmatch(rule)
    if bound:
        op, limit = bound.group(1), float(bound.group(2))
        return {
            ">=": lambda v: v >= limit,
            ">": lambda v: v > limit,
            "<=": lambda v: v <= limit,
            "<": lambda v: v < limit,
        }[op]
    raise ValueError(f"malformed range rule {rule!r}")


def _range_text(rule: str) -> str:
    return f"in {rule}" if _INTERVAL.fullmatch(rule) else rule


def _part_matches(pattern: str, part: str) -> bool:
    if pattern.startswith("<") and pattern.endswith(">"):
        return True
    if "[" in pattern:
        return re.fullmatch(pattern, part) is not None
    return pattern == part


# --------------------------------------------------------------------------- the keys

_RECORDING_READERS = {
    "drop": ("datasets", "workflows.restitution", "diagnosis.recordings"),
    "pendulum": ("datasets", "workflows.guide", "diagnosis.guide_diag"),
    "incline": ("datasets", "workflows.friction"),
    "repose": ("datasets", "workflows.repose"),
    "specimen_classes": ("datasets", "intrinsic", "shapes.mix"),
    "specimens": ("datasets", "intrinsic", "workflows.common", "report.dataset"),
    "hopper": ("datasets", "workflows.hopper"),
}


def _test_keys(test: str) -> list[Key]:
    """The keys every [tests.<test>] table may have: the recording and how to read it."""
    prefix = f"tests.{test}"
    recording_readers = _RECORDING_READERS[test]
    return [
        Key(
            prefix,
            TABLE,
            f"the {test} test: its recording and rig",
            ("datasets",),
            via=('config.get("tests", {})',),
        ),
        Key(
            f"{prefix}.recording",
            STRING,
            "the measured table, a CSV file inside the dataset (relative path)",
            recording_readers,
            via=(
                f'recording("{test}")',
                f"recording('{test}')",
                "recording(TEST)",
                'table["recording"]',
                'f"tests.{test}.recording"',
            ),
        ),
        Key(
            f"{prefix}.status",
            STRING,
            '"template": a table awaiting measurements, its value cells may be empty',
            ("datasets", "cli"),
            default="measured",
            choices=("measured", "template"),
            via=('f"tests.{test}.status"',),
        ),
        Key(
            f"{prefix}.optional_columns",
            STRINGS,
            "columns of the recording that only some rows fill (empty cells allowed)",
            ("datasets",),
            default=[],
        ),
    ]


def _specimen_key(test: str, readers: tuple[str, ...]) -> Key:
    return Key(
        f"tests.{test}.specimen",
        STRING,
        "the piece tested: a subtype, whole or cut (its sizes from [specimens.<subtype>] or the "
        "specimens table)",
        readers,
        default=REQUIRED,
    )


def _surface_key(test: str, what: str) -> Key:
    return Key(
        f"tests.{test}.surface",
        STRING,
        f"the surface {what} is made of: a [material.<surface>] of the dataset (default: its "
        "only surface; a name without its table is refused)",
        ("materials",),
        via=('f"tests.{test}.surface"',),
    )


def _face_key(test: str, readers: tuple[str, ...]) -> Key:
    return Key(
        f"tests.{test}.face_down",
        STRING,
        'face the specimen rests on: "skin", "cut" (its largest cut face) or "cutK" (its K-th '
        "cut plane; only as many as the subtype has cuts)",
        readers,
        default="skin",
        choices=FACES,
    )


_DROP = "tests.drop"
_PEND = "tests.pendulum"
_INC = "tests.incline"
_REP = "tests.repose"
_SPEC = "tests.specimens"
_HOP = "tests.hopper"
# the drop and incline workflows read face and rotation through workflows.common's
# specimen_as_recorded (f"tests.{test}.rotation"), as the recorded specimen's attributes
_ROTATION_VIA = ("recorded.rotation", "specimen.rotation")
_GUIDE_VIA = ('f"tests.{TEST}.guide_{prop}"',)
_SPHERE_VIA = ('f"tests.{TEST}.sphere_{prop}"',)
_HOPPER_RIG_VIA = ('f"tests.hopper.{key}"',)
_INCLINE_PROTOCOL_VIA = ('f"tests.incline.{key}"',)
_CONTACT_SURFACE_VIA = (
    'f"contact.potato_{s}_{prop}"',
    'f"contact.potato_{surface}_',
)
# a surface's name inside a contact key: contact.potato_<surface>_friction
SURFACE_PART = "[A-Za-z][A-Za-z0-9_]*"
_CONTACT_POTATO_VIA = ('f"contact.potato_potato_{prop}"',)

_CONTACT_READERS = ("materials", "workflows.repose")

KEYS: tuple[Key, ...] = (
    # [dataset]
    Key("dataset", TABLE, "who measured what", ("datasets",), default=REQUIRED),
    Key(
        "dataset.name",
        STRING,
        "letters, digits, '_' or '-' (used in file names and LIGGGHTS decks)",
        ("datasets",),
        default=REQUIRED,
    ),
    Key("dataset.cultivar", STRING, "the potato cultivar", ("cli", "report.dataset")),
    Key("dataset.source", STRING, "where the numbers come from", ("report.dataset",)),
    Key("dataset.description", STRING, "what the dataset holds", ("report.dataset",)),
    # [material.*]
    Key("material", TABLE, "bulk material values", ("materials",), default=REQUIRED),
    Key("material.potato", TABLE, "the tuber's flesh", ("materials",), default=REQUIRED),
    Key(
        "material.potato.density_kg_m3",
        NUMBER,
        "tuber density (water displacement); the clumps' density",
        (
            "materials",
            "workflows.common",
            "workflows.shapes",
            "shapes.mix",
            "report.dataset",
            "intrinsic",
        ),
        unit="kg/m³",
        default=REQUIRED,
        range="> 0",
    ),
    Key(
        "material.potato.density_range_kg_m3",
        PAIR,
        "measured spread of the density; density_kg_m3 must lie in it",
        ("intrinsic", "workflows.common"),
        unit="kg/m³",
        range="> 0",
    ),
    Key(
        "material.potato.density_sd_kg_m3",
        NUMBER,
        "sd of the density (compared with the specimens table's)",
        ("intrinsic",),
        unit="kg/m³",
        range=">= 0",
    ),
    Key(
        "material.potato.implied_density_tolerance_pct",
        NUMBER,
        "how far the density implied by a weighed specimen mass may leave density_range_kg_m3 "
        "before it is refused",
        ("workflows.common",),
        unit="%",
        default=10,
        range="[0, 100]",
    ),
    Key(
        "material.potato.shear_modulus_pa",
        NUMBER,
        "shear modulus G of the tuber",
        ("materials", "report.dataset"),
        unit="Pa",
        default=REQUIRED,
        range="> 0",
    ),
    Key(
        "material.potato.poisson_ratio",
        NUMBER,
        "Poisson's ratio of the tuber",
        ("materials", "report.dataset"),
        default=REQUIRED,
        range="[0, 0.5)",
    ),
    Key(
        "material.potato.moisture_wet_basis_pct",
        NUMBER,
        "moisture content, wet basis (oven)",
        ("intrinsic", "report.dataset"),
        unit="%",
        range="[0, 100]",
    ),
    Key(
        "material.potato.moisture_wet_basis_sd_pct",
        NUMBER,
        "sd of the moisture content",
        ("intrinsic",),
        unit="%",
        range="[0, 100]",
    ),
    Key(
        "material.<name>",
        TABLE,
        "a contact surface the tests' rigs are made of (steel, rubber, polyurethane, …), named "
        "as the tests' surface keys name it; at least one",
        ("materials",),
        via=('f"material.{s}.',),
    ),
    Key(
        "material.<name>.youngs_modulus_pa",
        NUMBER,
        "Young's modulus of the surface",
        ("materials", "report.dataset"),
        unit="Pa",
        default=REQUIRED,
        range="> 0",
        via=('f"material.{s}.youngs_modulus_pa"',),
    ),
    Key(
        "material.<name>.poisson_ratio",
        NUMBER,
        "Poisson's ratio of the surface",
        ("materials", "report.dataset"),
        default=REQUIRED,
        range="[0, 0.5)",
        via=('f"material.{s}.poisson_ratio"',),
    ),
    Key(
        "material.<name>.density_kg_m3",
        NUMBER,
        "density of the surface (listed in the report; the walls are not integrated)",
        ("report.dataset",),
        unit="kg/m³",
        range="> 0",
        via=('f"material.{s}.density_kg_m3"',),
    ),
    # [contact]
    Key("contact", TABLE, "the starting contact card", ("materials",), default=REQUIRED),
    Key(
        f"contact.potato_{SURFACE_PART}_restitution",
        NUMBER,
        "tuber-surface coefficient of restitution, one per [material.<surface>] (e.g. "
        "potato_steel_restitution)",
        _CONTACT_READERS
        + ("workflows.restitution", "workflows.friction", "diagnosis.incline_diag"),
        default=REQUIRED,
        range="(0, 1]",
        via=_CONTACT_SURFACE_VIA,
    ),
    Key(
        f"contact.potato_{SURFACE_PART}_friction",
        NUMBER,
        "tuber-surface static friction, one per surface",
        _CONTACT_READERS + ("workflows.friction", "diagnosis.synth"),
        default=REQUIRED,
        range=">= 0",
        via=_CONTACT_SURFACE_VIA,
    ),
    Key(
        f"contact.potato_{SURFACE_PART}_rolling_friction",
        NUMBER,
        "tuber-surface rolling friction, one per surface",
        _CONTACT_READERS + ("workflows.friction",),
        default=REQUIRED,
        range=">= 0",
        via=_CONTACT_SURFACE_VIA,
    ),
    Key(
        "contact.potato_potato_restitution",
        NUMBER,
        "tuber-tuber coefficient of restitution",
        _CONTACT_READERS + ("workflows.guide", "diagnosis.synth"),
        default=REQUIRED,
        range="(0, 1]",
        via=_CONTACT_POTATO_VIA,
    ),
    Key(
        "contact.potato_potato_friction",
        NUMBER,
        "tuber-tuber static friction",
        _CONTACT_READERS,
        default=REQUIRED,
        range=">= 0",
        via=_CONTACT_POTATO_VIA,
    ),
    Key(
        "contact.potato_potato_rolling_friction",
        NUMBER,
        "tuber-tuber rolling friction",
        _CONTACT_READERS,
        default=REQUIRED,
        range=">= 0",
        via=_CONTACT_POTATO_VIA,
    ),
    # [specimens.<name>]
    Key("specimens", TABLE, "representative pieces, one table per subtype", ("workflows.common",)),
    Key(
        "specimens.<name>",
        TABLE,
        "one piece, named by its subtype (e.g. single_cut_normal, whole)",
        ("workflows.common",),
        via=('f"specimens.{specimen}"',),
    ),
    *(
        Key(
            f"specimens.<name>.{dim}_mm",
            NUMBER,
            f"the piece's {what} (used when there is no specimens table)",
            ("workflows.common", "intrinsic"),
            unit="mm",
            range="> 0",
        )
        for dim, what in (
            ("length", "length (longest extent)"),
            ("width", "width (middle extent)"),
            ("thickness", "thickness (shortest extent, normal to the cut face)"),
        )
    ),
    Key(
        "specimens.<name>.mass_g",
        NUMBER,
        "the piece's weighed mass: the clump's density is set so that its mass equals it",
        ("workflows.common", "intrinsic"),
        unit="g",
        range="> 0",
    ),
    Key(
        "specimens.<name>.shape_index",
        NUMBER,
        "the piece's shape index (compared with the specimens table's)",
        ("intrinsic",),
        range="> 0",
    ),
    Key(
        "specimens.<name>.proportion",
        NUMBER,
        "the subtype's share of the sample (compared with the specimens table's)",
        ("intrinsic",),
        range="[0, 1]",
    ),
    # [tests]
    Key("tests", TABLE, "one table per laboratory test", ("datasets",)),
    # [tests.drop]
    *_test_keys("drop"),
    _specimen_key("drop", ("workflows.common", "workflows.restitution")),
    _surface_key("drop", "the plate"),
    _face_key("drop", ("workflows.common", "workflows.restitution")),
    Key(
        f"{_DROP}.release_tilt_deg",
        NUMBER,
        "tilt of the face-down normal from vertical at release",
        ("workflows.restitution", "diagnosis.drop_model"),
        unit="°",
        default=0,
        range="[0, 90]",
    ),
    Key(
        f"{_DROP}.release_tilt_sd_deg",
        NUMBER,
        "spread (sd) of the release tilt over the trials",
        ("workflows.restitution", "diagnosis.drop_model"),
        unit="°",
        default=0,
        range=">= 0",
    ),
    Key(
        f"{_DROP}.rotation",
        STRING,
        '"locked": the specimen is held from rotating (a drop guide)',
        ("workflows.common", "workflows.restitution", "diagnosis.drop_model"),
        default="free",
        choices=("free", "locked"),
        via=_ROTATION_VIA,
    ),
    Key(
        f"{_DROP}.friction",
        NUMBER,
        "plate friction during the drop (the study switches it off)",
        ("workflows.restitution", "diagnosis.drop_model"),
        default=0,
        range=">= 0",
    ),
    Key(
        f"{_DROP}.tracked_point",
        STRING,
        "the point a camera track follows: the centroid or the lowest point of the piece",
        ("diagnosis.drop_model",),
        default="centroid",
        choices=("centroid", "lowest"),
    ),
    Key(
        f"{_DROP}.calibration_height_mm",
        NUMBER,
        "release height the restitution is calibrated at (a height of the recording)",
        ("workflows.restitution",),
        unit="mm",
        default=REQUIRED,
        range="> 0",
    ),
    Key(
        f"{_DROP}.restitution_sweep",
        PAIR,
        "restitution range of the first sweep (widened if it misses)",
        ("workflows.restitution",),
        default=REQUIRED,
        range="(0, 1]",
    ),
    Key(
        f"{_DROP}.camera_fps",
        NUMBER,
        "frame rate of the drop camera (protocol; the diagnosis measures it from the tracks)",
        ("cli",),
        unit="frames/s",
        range="> 0",
    ),
    Key(
        f"{_DROP}.trials",
        STRING,
        "per-drop table (see below), for diagnose",
        ("diagnosis.recordings",),
    ),
    Key(
        f"{_DROP}.tracks",
        STRING,
        "camera tracks of the drops (see below), for diagnose",
        ("diagnosis.recordings",),
    ),
    # [tests.pendulum]
    *_test_keys("pendulum"),
    Key(
        f"{_PEND}.string_length_mm",
        NUMBER,
        "length of the pendulum strings (protocol; the simulation uses a guide)",
        ("cli",),
        unit="mm",
        range="> 0",
    ),
    Key(
        f"{_PEND}.guide_radius_mm",
        NUMBER,
        "centreline radius of the simulated semicircular guide",
        ("workflows.guide",),
        unit="mm",
        default=REQUIRED,
        range="> 0",
    ),
    Key(
        f"{_PEND}.guide_inner_diameter_mm",
        NUMBER,
        "bore of the simulated guide",
        ("workflows.guide",),
        unit="mm",
        default=REQUIRED,
        range="> 0",
    ),
    Key(
        f"{_PEND}.sphere_diameter_mm",
        NUMBER,
        "diameter of the surrogate spheres",
        ("workflows.guide",),
        unit="mm",
        default=REQUIRED,
        range="> 0",
    ),
    Key(
        f"{_PEND}.calibration_height_mm",
        NUMBER,
        "release height the restitution is calibrated at (a height of the recording)",
        ("workflows.guide",),
        unit="mm",
        default=REQUIRED,
        range="> 0",
    ),
    Key(
        f"{_PEND}.simulated_release_height_mm",
        NUMBER,
        "the study's simulated release height, reported beside the calibration height "
        "(default: calibration_height_mm)",
        ("workflows.guide",),
        unit="mm",
        range="> 0",
    ),
    Key(
        f"{_PEND}.restitution_sweep",
        PAIR,
        "restitution range of the first sweep",
        ("workflows.guide",),
        default=REQUIRED,
        range="(0, 1]",
    ),
    Key(
        f"{_PEND}.guide_material",
        STRING,
        "the surface the guide is made of (its stiffness only), a [material.<surface>] "
        "(default: the dataset's only surface)",
        ("materials",),
    ),
    Key(
        f"{_PEND}.guide_restitution",
        NUMBER,
        "sphere-guide restitution (LIGGGHTS needs e > 0.05)",
        ("workflows.guide",),
        default=REQUIRED,
        range="(0.05, 1]",
        via=_GUIDE_VIA,
    ),
    Key(
        f"{_PEND}.guide_friction",
        NUMBER,
        "sphere-guide friction",
        ("workflows.guide",),
        default=REQUIRED,
        range=">= 0",
        via=_GUIDE_VIA,
    ),
    Key(
        f"{_PEND}.guide_rolling_friction",
        NUMBER,
        "sphere-guide rolling friction",
        ("workflows.guide",),
        default=REQUIRED,
        range=">= 0",
        via=_GUIDE_VIA,
    ),
    Key(
        f"{_PEND}.sphere_friction",
        NUMBER,
        "sphere-sphere friction",
        ("workflows.guide",),
        default=REQUIRED,
        range=">= 0",
        via=_SPHERE_VIA,
    ),
    Key(
        f"{_PEND}.sphere_rolling_friction",
        NUMBER,
        "sphere-sphere rolling friction",
        ("workflows.guide",),
        default=REQUIRED,
        range=">= 0",
        via=_SPHERE_VIA,
    ),
    Key(
        f"{_PEND}.trials",
        STRING,
        "per-swing rises (see below), for diagnose",
        ("diagnosis.guide_diag",),
    ),
    # [tests.incline]
    *_test_keys("incline"),
    _specimen_key("incline", ("workflows.common", "workflows.friction")),
    _surface_key("incline", "the tilting plate"),
    _face_key("incline", ("workflows.common", "workflows.friction")),
    Key(
        f"{_INC}.rotation",
        STRING,
        '"locked" (held from rolling) or "free", in the sliding test; the rolling test is '
        "always free",
        ("workflows.common", "workflows.friction", "diagnosis.incline_diag"),
        default="locked",
        choices=("locked", "free"),
        via=_ROTATION_VIA,
    ),
    Key(
        f"{_INC}.tilt_rate_deg_s",
        NUMBER,
        "tilt rate of the plane",
        ("experiments.incline",),
        unit="°/s",
        default=REQUIRED,
        range="(0, 90]",
        via=_INCLINE_PROTOCOL_VIA,
    ),
    Key(
        f"{_INC}.tilt_ramp_s",
        NUMBER,
        "the tilt rate rises smoothly from 0 over this time",
        ("experiments.incline",),
        unit="s",
        default=REQUIRED,
        range="[0, 60]",
        via=_INCLINE_PROTOCOL_VIA,
    ),
    Key(
        f"{_INC}.max_angle_deg",
        NUMBER,
        "a run without onset stops at this angle",
        ("experiments.incline",),
        unit="°",
        default=REQUIRED,
        range="(0, 89]",
        via=_INCLINE_PROTOCOL_VIA,
    ),
    Key(
        f"{_INC}.onset_distance_mm",
        NUMBER,
        "onset: the centre of mass has moved this far along the plate",
        ("experiments.incline",),
        unit="mm",
        default=REQUIRED,
        range="(0, 50]",
        via=_INCLINE_PROTOCOL_VIA,
    ),
    Key(
        f"{_INC}.settle_speed_mm_s",
        NUMBER,
        "settled: kinetic energy below that of the clump at this speed",
        ("experiments.incline",),
        unit="mm/s",
        default=REQUIRED,
        range="(0, 1000]",
        via=_INCLINE_PROTOCOL_VIA,
    ),
    Key(
        f"{_INC}.settle_window_s",
        NUMBER,
        "window the settling kinetic energy is averaged over",
        ("experiments.incline",),
        unit="s",
        default=REQUIRED,
        range="(0, 1]",
        via=_INCLINE_PROTOCOL_VIA,
    ),
    Key(
        f"{_INC}.settle_max_s",
        NUMBER,
        "time limit for settling (at least settle_window_s)",
        ("experiments.incline",),
        unit="s",
        default=REQUIRED,
        range="(0, 60]",
        via=_INCLINE_PROTOCOL_VIA,
    ),
    *(
        Key(
            f"{_INC}.{mode}_friction_sweep",
            PAIR,
            f"{mode} friction range of the first sweep",
            ("workflows.friction",),
            default=REQUIRED,
            range=">= 0",
            via=('f"tests.incline.{mode}_friction_sweep"',),
        )
        for mode in ("sliding", "rolling")
    ),
    *(
        Key(
            f"{_INC}.{mode}_yaw_spread_deg",
            NUMBER,
            f"{mode} replicates: turn about the vertical, up to +- this",
            ("workflows.friction",),
            unit="°",
            default=REQUIRED,
            range="[0, 180]",
            via=('f"tests.incline.{mode}_yaw_spread_deg"',),
        )
        for mode in ("sliding", "rolling")
    ),
    Key(
        f"{_INC}.rolling_static_friction",
        NUMBER,
        "static friction during the rolling test (high, so the piece rolls, not slides)",
        ("workflows.friction",),
        default=REQUIRED,
        range=">= 0",
    ),
    Key(
        f"{_INC}.angle_resolution_deg",
        NUMBER,
        "reading resolution of the angle ruler",
        ("workflows.friction",),
        unit="°",
        default=REQUIRED,
        range="> 0",
    ),
    Key(
        f"{_INC}.trials",
        STRING,
        "per-trial onset angles (see below), for diagnose",
        ("diagnosis.incline_diag",),
    ),
    # [tests.repose]
    *_test_keys("repose"),
    _surface_key("repose", "the base plate and the cylinder"),
    Key(
        f"{_REP}.cylinder_inner_diameter_mm",
        NUMBER,
        "bore of the lifted cylinder",
        ("experiments.repose",),
        unit="mm",
        default=300,
        range="> 0",
    ),
    Key(
        f"{_REP}.cylinder_height_mm",
        NUMBER,
        "height of the cylinder",
        ("experiments.repose",),
        unit="mm",
        default=550,
        range="> 0",
    ),
    Key(
        f"{_REP}.plate_size_mm",
        NUMBER,
        "side of the square base plate",
        ("experiments.repose",),
        unit="mm",
        default=1000,
        range="> 0",
    ),
    Key(
        f"{_REP}.lift_speed_mm_s",
        NUMBER,
        "lifting speed of the cylinder",
        ("experiments.repose",),
        unit="mm/s",
        default=50,
        range="> 0",
    ),
    Key(
        f"{_REP}.camera_fps",
        NUMBER,
        "frame rate of the pile camera (protocol)",
        ("cli",),
        unit="frames/s",
        range="> 0",
    ),
    Key(
        f"{_REP}.factor_ranges",
        TABLE,
        "low and high levels of the six contact factors of the screening",
        ("workflows.repose",),
        default=REQUIRED,
    ),
    Key(
        f"{_REP}.factor_ranges.X[1-6]",
        PAIR,
        "X1..X6: tuber-steel restitution, static, rolling friction; tuber-tuber restitution, "
        "static, rolling friction",
        ("workflows.repose",),
        default=REQUIRED,
        range=">= 0",
        via=('"tests.repose.factor_ranges"',),
    ),
    Key(
        f"{_REP}.held_tuber_steel_friction",
        NUMBER,
        "tuber-steel friction held in the optimisation (default: contact.potato_steel_friction)",
        ("workflows.repose",),
        range=">= 0",
    ),
    # [tests.specimen_classes], [tests.specimens]
    *_test_keys("specimen_classes"),
    *_test_keys("specimens"),
    Key(
        f"{_SPEC}.caliper_resolution_mm",
        NUMBER,
        "resolution of the caliper the sizes were read with (protocol)",
        ("cli",),
        unit="mm",
        range="> 0",
    ),
    Key(
        f"{_SPEC}.drying_temperature_degc",
        NUMBER,
        "oven temperature of the moisture boxes (protocol)",
        ("cli",),
        unit="°C",
        range="(0, 300]",
    ),
    Key(
        f"{_SPEC}.drying_time_h",
        NUMBER,
        "oven time of the moisture boxes (protocol)",
        ("cli",),
        unit="h",
        range="> 0",
    ),
    # [tests.hopper]
    *_test_keys("hopper"),
    _surface_key("hopper", "the bowl and its track"),
    Key(
        f"{_HOP}.height_mm",
        NUMBER,
        "bowl height",
        ("experiments.hopper",),
        unit="mm",
        default=240,
        range="> 0",
        via=_HOPPER_RIG_VIA,
    ),
    Key(
        f"{_HOP}.max_diameter_mm",
        NUMBER,
        "bowl diameter at the rim",
        ("experiments.hopper",),
        unit="mm",
        default=500,
        range="> 0",
        via=_HOPPER_RIG_VIA,
    ),
    Key(
        f"{_HOP}.frequency_hz",
        NUMBER,
        "vibration frequency (within frequency_range_hz)",
        ("experiments.hopper",),
        unit="Hz",
        default=50,
        range="> 0",
        via=_HOPPER_RIG_VIA,
    ),
    Key(
        f"{_HOP}.frequency_range_hz",
        PAIR,
        "frequencies the drive allows",
        ("experiments.hopper",),
        unit="Hz",
        default=[40, 100],
        range="> 0",
    ),
    Key(
        f"{_HOP}.voltages_v",
        NUMBERS,
        "controller voltages of the protocol",
        ("workflows.hopper",),
        unit="V",
        default=[110, 120, 130, 140, 150, 160, 170],
        range="> 0",
    ),
    Key(
        f"{_HOP}.discharge_tubers",
        INTEGER,
        "tubers loaded for the discharge-time test",
        ("workflows.hopper",),
        default=60,
        range=">= 1",
    ),
    Key(
        f"{_HOP}.flow_tubers",
        INTEGER,
        "tubers loaded for the mass-flow test",
        ("workflows.hopper",),
        default=120,
        range=">= 1",
    ),
    Key(
        f"{_HOP}.replicates",
        INTEGER,
        "repeats per voltage",
        ("workflows.hopper",),
        default=5,
        range=">= 1",
    ),
    Key(
        f"{_HOP}.simulated_time_s",
        NUMBER,
        "the study's simulated time",
        ("workflows.hopper",),
        unit="s",
        default=60,
        range="> 0",
    ),
    Key(
        f"{_HOP}.track_pitch_mm",
        NUMBER,
        "rise of the spiral track per turn",
        ("experiments.hopper",),
        unit="mm",
        default=100,
        range="[20, 500]",
        via=_HOPPER_RIG_VIA,
    ),
    Key(
        f"{_HOP}.track_width_mm",
        NUMBER,
        "width of the spiral track",
        ("experiments.hopper",),
        unit="mm",
        default=60,
        range="[10, 300]",
        via=_HOPPER_RIG_VIA,
    ),
    Key(
        f"{_HOP}.bottom_inclination_deg",
        NUMBER,
        "fall of the conical bottom from the axis to the wall",
        ("experiments.hopper",),
        unit="°",
        default=10,
        range="[0, 30]",
        via=_HOPPER_RIG_VIA,
    ),
    Key(
        f"{_HOP}.track_rim_clearance_mm",
        NUMBER,
        "the track ends this far below the rim, at the outlet",
        ("experiments.hopper",),
        unit="mm",
        default=50,
        range="> 0",
        via=_HOPPER_RIG_VIA,
    ),
    Key(
        f"{_HOP}.chute_slope_deg",
        NUMBER,
        "the outlet chute falls outward at this angle",
        ("experiments.hopper",),
        unit="°",
        default=5,
        range="[0, 30]",
        via=_HOPPER_RIG_VIA,
    ),
    Key(
        f"{_HOP}.spring_radius_mm",
        NUMBER,
        "installation radius of the main springs",
        ("experiments.hopper",),
        unit="mm",
        default=200,
        range="[10, 2000]",
        via=_HOPPER_RIG_VIA,
    ),
    Key(
        f"{_HOP}.spring_angle_deg",
        NUMBER,
        "inclination of the main springs",
        ("experiments.hopper",),
        unit="°",
        default=20,
        range="[1, 80]",
        via=_HOPPER_RIG_VIA,
    ),
    Key(
        f"{_HOP}.amplitude_recording",
        STRING,
        "controller voltage -> vertical amplitude table (voltage_v, z0_mm[, phi0_deg])",
        ("workflows.hopper",),
        default=REQUIRED,
    ),
    Key(
        f"{_HOP}.amplitude_status",
        STRING,
        '"placeholder": the amplitude table is not measured',
        ("workflows.hopper",),
        default="measured",
        choices=("measured", "placeholder"),
    ),
    Key(
        f"{_HOP}.amplitude_accuracy",
        NUMBER,
        "relative sd of a measured amplitude table's scale",
        ("diagnosis.hopper_diag",),
        range="[0, 1]",
    ),
    Key(
        f"{_HOP}.flow_window",
        PAIR,
        "the steady mass flow: mean rate between these fractions of the load",
        ("workflows.hopper",),
        default=[0.2, 0.8],
        range="[0, 1]",
    ),
    Key(
        f"{_HOP}.trials",
        STRING,
        "per-test discharges (see below), for diagnose",
        ("diagnosis.hopper_diag",),
    ),
    Key(
        f"{_HOP}.counts",
        STRING,
        "cumulative count of tubers out per trial (see below), for diagnose",
        ("diagnosis.hopper_diag",),
    ),
    # [assumptions]
    Key(
        "assumptions",
        TABLE,
        'every value the measurements do not give: "dotted.key" = "reason"',
        ("datasets", "report.dataset"),
    ),
    Key(
        "assumptions.<key>",
        STRING,
        "why the value at that dotted key is assumed (the key must point at a value)",
        ("datasets", "report.dataset"),
        via=('config.get("assumptions", {})', "dataset.assumptions"),
    ),
)

# The value columns a test's recording may hold, where the test declares them (any other
# column of that recording is refused): observable -> meaning. Each is written bare (a row
# per pile) or as ``_mean`` with ``_sd`` (a row of means), beside ``n``.
RECORDING_COLUMNS: dict[str, dict[str, str]] = {
    "repose": {
        "angle_of_repose_deg": "the heap's angle of repose (required)",
        "collapse_time_s": "seconds from the cylinder's start until the heap's top has fallen "
        "half the way from the filled column's top to the heap's final height (the pile "
        "camera's frames); with the angle it fixes the tuber-tuber static friction",
        "heap_height_mm": "the final heap's height above the plate (its top, one standing "
        "tuber left out)",
        "runout_mm": "distance from the cylinder's axis to the farthest tubers (the farthest "
        "one in a hundred, the odd stray left out)",
    },
}

# Columns of the optional per-trial files (required, optional), for the reference.
TRIAL_FILES: dict[str, tuple[tuple[str, ...], tuple[str, ...], str]] = {
    "tests.drop.trials": (
        ("trial_id", "order", "elapsed_min", "release_height_mm", "face", "mass_g"),
        ("subtype", "length_mm", "width_mm", "thickness_mm"),
        "one row per drop; face (skin, cut, cutK) and the specimen's subtype and measured "
        "sizes override the test's",
    ),
    "tests.drop.tracks": (
        ("trial_id", "t_s", "z_mm"),
        ("x_mm",),
        "the camera track of each drop: height above the plate of tests.drop.tracked_point",
    ),
    "tests.pendulum.trials": (
        ("trial_id", "order", "elapsed_min", "release_height_mm", "h1_rise_mm", "h2_rise_mm"),
        ("striker_mass_g", "target_mass_g"),
        "one row per swing",
    ),
    "tests.incline.trials": (
        ("trial_id", "order", "elapsed_min", "face", "mass_g", "onset_deg"),
        (),
        "one row per tilt",
    ),
    "tests.hopper.trials": (
        ("trial_id", "order", "elapsed_min", "voltage_v", "n_tubers", "discharge_s"),
        ("half_s",),
        "one row per discharge",
    ),
    "tests.hopper.counts": (
        ("trial_id", "time_s", "count"),
        (),
        "cumulative count of tubers out, rows in time order, on the trial's stopwatch clock",
    ),
}


# --------------------------------------------------------------------------- look-ups


def find(parts: tuple[str, ...] | str) -> Key | None:
    """The schema entry of a key path (a tuple of parts or a dotted string), or None.

    A literal entry wins over a pattern (``tests.drop`` before ``specimens.<name>``).
    """
    if isinstance(parts, str):
        parts = tuple(parts.split("."))
    return _find(tuple(parts))


@functools.lru_cache(maxsize=8192)
def _find(parts: tuple[str, ...]) -> Key | None:  # KEYS is a constant tuple
    candidates = [k for k in KEYS if k.matches(parts) and not _named_elsewhere(k, parts)]
    if not candidates:
        return None
    return min(candidates, key=lambda k: sum(p.startswith("<") or "[" in p for p in k.parts))


def _named_elsewhere(key: Key, parts: tuple[str, ...]) -> bool:
    """Whether a pattern part of ``key`` stands for a name the schema gives literally at that
    place: ``material.potato.youngs_modulus_pa`` is no surface's key (potato's are its own)."""
    for i, pattern in enumerate(key.parts):
        if pattern.startswith("<") and parts[i] in _literal_names(parts[:i]):
            return True
    return False


@functools.lru_cache(maxsize=256)
def _literal_names(prefix: tuple[str, ...]) -> frozenset[str]:
    return frozenset(
        k.parts[len(prefix)]
        for k in KEYS
        if len(k.parts) > len(prefix)
        and k.parts[: len(prefix)] == prefix
        and not k.parts[len(prefix)].startswith("<")
    )


def entry(dotted: str) -> Key:
    """The schema entry of ``dotted``; a key not in the schema is a programming error."""
    found = find(dotted)
    if found is None:
        raise PotatodemError(
            f"dataset key '{dotted}' is not in potatodem.schema: add it there (with its "
            "type, default and readers) before reading it"
        )
    return found


def default(dotted: str) -> Any:
    """The schema default of ``dotted``: a value, or :data:`REQUIRED` / :data:`OPTIONAL`."""
    return entry(dotted).default


def children(parts: tuple[str, ...]) -> list[str]:
    """Names the schema knows directly under the table ``parts`` (patterns left out)."""
    names = []
    for k in KEYS:
        own = k.parts
        if len(own) == len(parts) + 1 and all(
            _part_matches(p, q) for p, q in zip(own[:-1], parts, strict=True)
        ):
            last = own[-1]
            if last.startswith("<"):
                continue
            if "[" in last:  # X[1-6] -> X1 .. X6
                names += [m for m in _expand(last)]
            else:
                names.append(last)
    return names


def _expand(pattern: str) -> list[str]:
    found = re.fullmatch(r"([^\[]*)\[(\d)-(\d)\]", pattern)
    if not found:
        return []
    head, lo, hi = found.group(1), int(found.group(2)), int(found.group(3))
    return [f"{head}{i}" for i in range(lo, hi + 1)]


def suggest(parts: tuple[str, ...]) -> str | None:
    """The known key nearest a misspelt one, among the keys valid at that place."""
    known = children(parts[:-1])
    close = difflib.get_close_matches(parts[-1], known, n=1, cutoff=0.6)
    return ".".join(parts[:-1] + (close[0],)) if close else None


def faces_of(subtype: str) -> tuple[str, ...]:
    """The faces a subtype can rest on: skin, cut and cut1..cutN for its N cuts."""
    n = SUBTYPES[subtype][0]
    if not n:  # a whole tuber has skin only
        return ("skin",)
    return ("skin", "cut", *(f"cut{i}" for i in range(1, n + 1)))


# --------------------------------------------------------------------------- reference


def _shown(value: Any) -> str:
    if value is REQUIRED:
        return "required"
    if value is OPTIONAL:
        return "—"
    if isinstance(value, str):
        return f'`"{value}"`'
    if isinstance(value, list):
        return "`[" + ", ".join(f"{v:g}" if _is_number(v) else repr(v) for v in value) + "]`"
    if isinstance(value, bool):
        return f"`{str(value).lower()}`"
    return f"`{value:g}`" if _is_number(value) else f"`{value}`"


def _allowed(key: Key) -> str:
    if key.choices:
        return ", ".join(f'`"{c}"`' for c in key.choices)
    if key.range:
        return _range_text(key.range).replace("in ", "", 1)
    return ""


def shown_path(key: Key) -> str:
    """A key's path as the reference shows it (a surface's name as ``<surface>``)."""
    path = key.path.replace("X[1-6]", "X1…X6").replace(SURFACE_PART, "<surface>")
    return path.replace("material.<name>", "material.<surface>")


def markdown_reference() -> str:
    """The reference table of every ``dataset.toml`` key (and the trial files)."""
    lines = [
        "| key | type (unit) | allowed | default | read by | meaning |",
        "|---|---|---|---|---|---|",
    ]
    for key in KEYS:
        if key.type == TABLE and key.path not in ("specimens.<name>", "tests.repose.factor_ranges"):
            continue
        kind = key.type + (f" ({key.unit})" if key.unit else "")
        readers = ", ".join(f"`{r}`" for r in key.readers)
        path = shown_path(key)
        allowed = _allowed(key).replace(">=", "≥").replace("<=", "≤")
        description = key.description.replace("|", "/")
        lines.append(
            f"| `{path}` | {kind} | {allowed} | {_shown(key.default)} | {readers} | {description} |"
        )
    lines += [
        "",
        "Optional per-trial files (named by the keys above), for `diagnose`:",
        "",
        "| file | columns | optional columns | rows |",
        "|---|---|---|---|",
    ]
    for name, (required, optional, what) in TRIAL_FILES.items():
        lines.append(
            f"| `{name}` | {', '.join(required)} | {', '.join(optional) or '—'} | {what} |"
        )
    lines += [
        "",
        "Value columns of the recordings that declare them (any other column is refused; each "
        "bare, a row per trial, or as `_mean` with `_sd`, beside `n`):",
        "",
        "| recording | column | meaning |",
        "|---|---|---|",
    ]
    for test, columns in RECORDING_COLUMNS.items():
        for column, meaning in columns.items():
            lines.append(f"| `tests.{test}.recording` | `{column}` | {meaning} |")
    return "\n".join(lines) + "\n"


def rewrite_readme(path: Path) -> bool:
    """Put :func:`markdown_reference` between the markers of ``path``; True if it changed."""
    text = path.read_text(encoding="utf-8")
    start, stop = text.index(BEGIN) + len(BEGIN), text.index(END)
    new = text[:start] + "\n" + markdown_reference() + text[stop:]
    if new != text:
        path.write_text(new, encoding="utf-8")
    return new != text


def readme_block(text: str) -> str:
    """The generated block of a Markdown text (between the markers, without them)."""
    start, stop = text.index(BEGIN) + len(BEGIN), text.index(END)
    return text[start:stop].lstrip("\n")


if __name__ == "__main__":  # python -m potatodem.schema docs/dataset.md
    target = Path(sys.argv[1] if len(sys.argv) > 1 else "docs/dataset.md")
    changed = rewrite_readme(target)
    print(f"{target}: {'rewritten' if changed else 'up to date'}")
