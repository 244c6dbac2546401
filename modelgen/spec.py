"""Load and validate a model spec (TOML, see specs/gait2d.toml).

A spec is plain data: segments (a tree rooted at a planar floating base), their coordinates,
anthropometric ratios and contact spheres. Every problem is reported with the file and the field.
"""
from __future__ import annotations

import hashlib
import keyword
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

SPECS_DIR = Path(__file__).parent / "specs"

_NAME = re.compile(r"^[a-z][a-z0-9_]*$")
_ATTACH = ("origin", "distal", "point")


class SpecError(ValueError):
    """A model spec is malformed; the message names the file and the field."""


@dataclass(frozen=True)
class Contact:
    name: str
    position: tuple[float, float]  # fraction of the segment length, segment frame
    radius: float  # fraction of the segment length


@dataclass(frozen=True)
class Segment:
    name: str
    parent: str  # "ground" for the floating base
    attach: str  # where on the parent the joint sits: "origin", "distal" or "point" (joint_position)
    coordinates: tuple[str, ...]
    mass_fraction: float
    length_fraction: float
    com: tuple[float, float]
    gyration_fraction: float
    contacts: tuple[Contact, ...] = ()
    joint_position: tuple[float, float] | None = None  # attach = "point": fractions of the parent's length

    @property
    def is_base(self) -> bool:
        return self.parent == "ground"


@dataclass(frozen=True)
class ModelSpec:
    name: str
    description: str
    citation: str
    body_mass_kg: float
    height_m: float
    gravity_m_s2: float
    segments: tuple[Segment, ...]
    joint_torques: tuple[str, ...]
    source: str = "<memory>"
    sha256: str = ""
    raw: dict = field(default_factory=dict, repr=False, compare=False)

    @property
    def coordinates(self) -> tuple[str, ...]:
        return tuple(c for s in self.segments for c in s.coordinates)

    @property
    def contacts(self) -> tuple[tuple[Segment, Contact], ...]:
        return tuple((s, c) for s in self.segments for c in s.contacts)

    def segment(self, name: str) -> Segment:
        return next(s for s in self.segments if s.name == name)


def load_spec(path: str | Path) -> ModelSpec:
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise SpecError(f"{path}: cannot read model spec: {exc.strerror}") from None
    try:
        raw = tomllib.loads(data.decode("utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise SpecError(f"{path}: not valid TOML: {exc}") from None
    spec = parse_spec(raw, source=str(path))
    return ModelSpec(**{**spec.__dict__, "sha256": hashlib.sha256(data).hexdigest()})


def _require(where: str, table: dict, key: str, kind: type | tuple):
    if key not in table:
        raise SpecError(f"{where}: missing field '{key}'")
    value = table[key]
    if isinstance(kind, tuple) and float in kind and isinstance(value, int) and not isinstance(value, bool):
        value = float(value)
    if not isinstance(value, kind) or isinstance(value, bool):
        raise SpecError(f"{where}: field '{key}' must be {_kind_name(kind)}, got {value!r}")
    return value


def _kind_name(kind) -> str:
    kinds = kind if isinstance(kind, tuple) else (kind,)
    return " or ".join({str: "a string", float: "a number", int: "a number", list: "a list",
                        dict: "a table"}[k] for k in kinds if k is not int or float not in kinds)


def _positive(where: str, table: dict, key: str) -> float:
    value = _require(where, table, key, (float, int))
    if not value > 0:
        raise SpecError(f"{where}: field '{key}' must be positive, got {value!r}")
    return float(value)


def _pair(where: str, table: dict, key: str) -> tuple[float, float]:
    value = _require(where, table, key, list)
    if len(value) != 2 or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
        raise SpecError(f"{where}: field '{key}' must be two numbers [x, y], got {value!r}")
    return (float(value[0]), float(value[1]))


def _name(where: str, table: dict, key: str, taken: set[str]) -> str:
    value = _require(where, table, key, str)
    if not _NAME.match(value) or keyword.iskeyword(value):
        raise SpecError(f"{where}: field '{key}' = {value!r} is not a valid name "
                        "(lower case letters, digits and _, starting with a letter)")
    if value in taken:
        raise SpecError(f"{where}: field '{key}' = {value!r} is already used")
    taken.add(value)
    return value


def parse_spec(raw: dict, source: str = "<memory>") -> ModelSpec:
    model = _require(f"{source}: [model]", raw, "model", dict)
    where = f"{source}: [model]"
    names: set[str] = set()
    name = _name(where, model, "name", set())
    raw_segments = raw.get("segment")
    if not isinstance(raw_segments, list) or not raw_segments:
        raise SpecError(f"{source}: field 'segment' must hold at least one [[segment]] table")

    segments: list[Segment] = []
    coordinates: set[str] = set()
    for i, seg in enumerate(raw_segments):
        where = f"{source}: [[segment]] #{i + 1}"
        seg_name = _name(where, seg, "name", names)
        where = f"{source}: segment '{seg_name}'"
        parent = _require(where, seg, "parent", str)
        known = {s.name for s in segments}
        if parent != "ground" and parent not in known:
            raise SpecError(f"{where}: field 'parent' names unknown segment {parent!r}"
                            f" (segments defined before it: {sorted(known) or 'none'}; or 'ground')")
        coords = _require(where, seg, "coordinates", list)
        want = 3 if parent == "ground" else 1
        if len(coords) != want:
            raise SpecError(f"{where}: field 'coordinates' must list {want} name(s) "
                            f"({'x, y, pitch of the floating base' if want == 3 else 'the joint angle'}), got {coords!r}")
        for c in coords:
            _name(where, {"coordinates": c}, "coordinates", coordinates)
        if parent == "ground":
            if segments:
                raise SpecError(f"{where}: field 'parent' = 'ground' is allowed only for the first segment")
            attach = "origin"
        else:
            attach = _require(where, seg, "attach", str)
            if attach not in _ATTACH:
                raise SpecError(f"{where}: field 'attach' must be one of {_ATTACH}, got {attach!r}")
        joint_position = _pair(where, seg, "joint_position") if attach == "point" else None
        contacts = []
        for j, con in enumerate(seg.get("contact", [])):
            cw = f"{where}: [[segment.contact]] #{j + 1}"
            cname = _name(cw, con, "name", names)
            cw = f"{where}: contact '{cname}'"
            contacts.append(Contact(cname, _pair(cw, con, "position"), _positive(cw, con, "radius")))
        segments.append(Segment(
            name=seg_name, parent=parent, attach=attach, coordinates=tuple(coords),
            mass_fraction=_positive(where, seg, "mass_fraction"),
            length_fraction=_positive(where, seg, "length_fraction"),
            com=_pair(where, seg, "com"),
            gyration_fraction=_positive(where, seg, "gyration_fraction"),
            contacts=tuple(contacts),
            joint_position=joint_position,
        ))
    if not segments[0].is_base:
        raise SpecError(f"{source}: segment '{segments[0].name}': the first segment must have parent = 'ground'")

    actuation = raw.get("actuation", {})
    torques = tuple(actuation.get("joint_torques", []))
    for t in torques:
        if t not in coordinates or t in segments[0].coordinates:
            raise SpecError(f"{source}: [actuation]: field 'joint_torques' names {t!r}, "
                            f"which is not a joint coordinate (joints: {[s.coordinates[0] for s in segments[1:]]})")
    if len(set(torques)) != len(torques):
        raise SpecError(f"{source}: [actuation]: field 'joint_torques' lists a joint twice: {list(torques)}")

    where = f"{source}: [model]"
    return ModelSpec(
        name=name,
        description=_require(where, model, "description", str),
        citation=_require(where, model, "citation", str),
        body_mass_kg=_positive(where, model, "body_mass_kg"),
        height_m=_positive(where, model, "height_m"),
        gravity_m_s2=_positive(where, model, "gravity_m_s2"),
        segments=tuple(segments),
        joint_torques=torques,
        source=source,
        raw=raw,
    )
