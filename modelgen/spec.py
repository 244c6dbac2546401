"""Load and validate a model spec (TOML, see specs/gait2d.toml).

A spec is plain data: segments (a tree rooted at a planar floating base), their coordinates,
anthropometric ratios and contact spheres. Every problem is reported with the file and the field.
Whatever passes here derives and emits C that compiles: names cannot clash in the C, numbers are
finite, and text cannot end a C comment.
"""
from __future__ import annotations

import hashlib
import keyword
import math
import re
import reprlib
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

SPECS_DIR = Path(__file__).resolve().parent / "specs"

_NAME = re.compile(r"^[a-z][a-z0-9_]*$")
# With the longest suffix the generator adds (`<model>_contact_kinematics`), a name of 40 characters
# stays within C99's 63 significant characters and far from file-name limits.
MAX_NAME = 40
# Larger than any ratio or SI value of a body, and small enough that every product derive.py forms
# from them (inertia = m (k l)^2, scaled by body mass and height^2) stays finite.
MAX_MAGNITUDE = 1e6
_ATTACH = ("origin", "distal", "point")

# What the generated C already calls its own names (emit.py), in the functions that declare a spec's
# symbols as locals: a symbol of the same name would not compile, or would quietly mean the other.
_RESERVED = {
    "an argument or local of the generated functions": {
        "t", "x", "p", "inputs", "xdot", "mass_matrix", "forcing", "kinematics", "jacobian", "energy",
        "points", "accel", "status", "i", "f", "residual_x", "forcing_inputs"},
    "a C keyword": {
        "auto", "break", "case", "char", "const", "continue", "default", "do", "double", "else", "entry",
        "enum", "extern", "float", "for", "goto", "if", "inline", "int", "long", "register", "restrict",
        "return", "short", "signed", "sizeof", "static", "struct", "switch", "typedef", "union",
        "unsigned", "void", "volatile", "while"},
    "a math.h function or macro": {
        "acos", "acosh", "asin", "asinh", "atan", "atan2", "atanh", "cbrt", "ceil", "copysign", "cos",
        "cosh", "erf", "erfc", "exp", "exp2", "expm1", "fabs", "fdim", "floor", "fma", "fmax", "fmin",
        "fmod", "frexp", "hypot", "ilogb", "ldexp", "lgamma", "llrint", "llround", "log", "log10",
        "log1p", "log2", "logb", "lrint", "lround", "modf", "nan", "nearbyint", "nextafter",
        "nexttoward", "pow", "remainder", "remquo", "rint", "round", "scalbln", "scalbn", "sin", "sinh",
        "sqrt", "tan", "tanh", "tgamma", "trunc", "math_errhandling"},
}
_CSE_TEMPORARY = re.compile(r"^w[0-9]+$")  # emit.py's common subexpressions: w0, w1, ...
# The model name prefixes the C globals and names the extension gaitsim._<name>.
_RESERVED_MODELS = {"gs": "the prefix of gaitsim_model.h's own names",
                    "kernels": "gaitsim's own extension gaitsim._kernels",
                    "sim": "gaitsim's own extension gaitsim._sim"}
_BASE_POINTS = {"hip": "the floating base's origin (hip)", "shoulder": "the top of the floating base (shoulder)",
                "com": "the whole-body COM"}  # points derive.py always adds

_FIELDS = {
    "spec": {"model", "segment", "actuation"},
    "model": {"name", "description", "citation", "body_mass_kg", "height_m", "gravity_m_s2"},
    "segment": {"name", "parent", "attach", "joint_position", "coordinates", "mass_fraction",
                "length_fraction", "com", "gyration_fraction", "contact"},
    "contact": {"name", "position", "radius"},
    "actuation": {"joint_torques", "external_forces"},
}

_shown = reprlib.Repr()  # values in messages: a 10 MB string in a spec must not become a 10 MB message
_shown.maxstring, _shown.maxother = 60, 60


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
    external_forces: tuple[str, ...] = ()  # segments with a force input (ext_<segment>_fx, _fy) at their COM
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
        text = data.decode("utf-8-sig")  # the BOM some editors write is not part of the TOML
    except UnicodeDecodeError as exc:
        raise SpecError(f"{path}: not UTF-8 text (byte 0x{data[exc.start]:02x} at offset {exc.start}); "
                        "save the spec as UTF-8") from None
    try:
        raw = tomllib.loads(text)
    except (tomllib.TOMLDecodeError, RecursionError) as exc:
        raise SpecError(f"{path}: not valid TOML: {exc}") from None
    spec = parse_spec(raw, source=str(path))
    return ModelSpec(**{**spec.__dict__, "sha256": hashlib.sha256(data).hexdigest()})


def _table(where: str, value) -> dict:
    if not isinstance(value, dict):
        raise SpecError(f"{where}: must be a table, got {_shown.repr(value)}")
    return value


def _known(where: str, table: dict, kind: str) -> None:
    # A misspelt field would otherwise be ignored and its default used without a word.
    unknown = sorted(set(table) - _FIELDS[kind])
    if unknown:
        raise SpecError(f"{where}: unknown field {unknown[0]!r} (known: {', '.join(sorted(_FIELDS[kind]))})")


_KIND_NAMES = {str: "a string", list: "a list", dict: "a table"}


def _require(where: str, table: dict, key: str, kind: type):
    if key not in table:
        raise SpecError(f"{where}: missing field '{key}'")
    value = table[key]
    if not isinstance(value, kind) or isinstance(value, bool):
        raise SpecError(f"{where}: field '{key}' must be {_KIND_NAMES[kind]}, got {_shown.repr(value)}")
    return value


def _finite(where: str, key: str, value) -> float:
    if not isinstance(value, (int, float)) or isinstance(value, bool):
        raise SpecError(f"{where}: field '{key}' must be a number, got {_shown.repr(value)}")
    if isinstance(value, float) and not math.isfinite(value):
        raise SpecError(f"{where}: field '{key}' must be a finite number, got {value!r}")
    if abs(value) > MAX_MAGNITUDE:
        raise SpecError(f"{where}: field '{key}' must be at most {MAX_MAGNITUDE:g} in magnitude, "
                        f"got {_shown.repr(value)}")
    return float(value)


def _positive(where: str, table: dict, key: str) -> float:
    if key not in table:
        raise SpecError(f"{where}: missing field '{key}'")
    value = _finite(where, key, table[key])
    if not value > 0:
        raise SpecError(f"{where}: field '{key}' must be positive, got {table[key]!r}")
    return value


def _pair(where: str, table: dict, key: str) -> tuple[float, float]:
    value = _require(where, table, key, list)
    if len(value) != 2:
        raise SpecError(f"{where}: field '{key}' must be two numbers [x, y], got {_shown.repr(value)}")
    return (_finite(where, key, value[0]), _finite(where, key, value[1]))


def _text(where: str, table: dict, key: str) -> str:
    value = _require(where, table, key, str)
    # It is printed inside a C comment (the header) and a C string literal (the metadata).
    if not value.isprintable() or "*/" in value:
        raise SpecError(f"{where}: field '{key}' must be one line of printable text without '*/', "
                        f"got {_shown.repr(value)}")
    return value


def _name(where: str, table: dict, key: str, taken: set[str]) -> str:
    value = _require(where, table, key, str)
    if not _NAME.match(value) or keyword.iskeyword(value):
        raise SpecError(f"{where}: field '{key}' = {_shown.repr(value)} is not a valid name "
                        "(lower case letters, digits and _, starting with a letter)")
    if len(value) > MAX_NAME:
        raise SpecError(f"{where}: field '{key}' = {_shown.repr(value)} is {len(value)} characters long "
                        f"(at most {MAX_NAME})")
    if value in taken:
        raise SpecError(f"{where}: field '{key}' = {value!r} is already used")
    taken.add(value)
    return value


def reserved(name: str) -> str | None:
    """Why the generated C cannot declare `name` as a symbol of the model, or None if it can."""
    if _CSE_TEMPORARY.match(name):
        return "a temporary of the generated functions"
    return next((why for why, names in _RESERVED.items() if name in names), None)


def _symbol(where: str, key: str, value: str) -> None:
    # Coordinates are the one spec name that the C declares as it stands, without a prefix or suffix.
    why = reserved(value)
    if why:
        raise SpecError(f"{where}: field '{key}' = {value!r} is reserved: it is {why}")


def parse_spec(raw: dict, source: str = "<memory>") -> ModelSpec:
    _known(source, raw, "spec")
    where = f"{source}: [model]"
    model = _require(source, raw, "model", dict)
    _known(where, model, "model")
    name = _name(where, model, "name", set())
    if name in _RESERVED_MODELS:
        raise SpecError(f"{where}: field 'name' = {name!r} is reserved: it is {_RESERVED_MODELS[name]}")
    raw_segments = raw.get("segment")
    if not isinstance(raw_segments, list) or not raw_segments:
        raise SpecError(f"{source}: field 'segment' must hold at least one [[segment]] table")

    names: set[str] = {"ground"}  # "ground" is the parent of the floating base, not a segment
    segments: list[Segment] = []
    coordinates: set[str] = set()
    for i, seg in enumerate(raw_segments):
        where = f"{source}: [[segment]] #{i + 1}"
        seg = _table(where, seg)
        seg_name = _name(where, seg, "name", names)
        where = f"{source}: segment '{seg_name}'"
        _known(where, seg, "segment")
        parent = _require(where, seg, "parent", str)
        known = {s.name for s in segments}
        if parent != "ground" and parent not in known:
            raise SpecError(f"{where}: field 'parent' names unknown segment {_shown.repr(parent)}"
                            f" (segments defined before it: {sorted(known) or 'none'}; or 'ground')")
        coords = _require(where, seg, "coordinates", list)
        want = 3 if parent == "ground" else 1
        if len(coords) != want:
            raise SpecError(f"{where}: field 'coordinates' must list {want} name(s) "
                            f"({'x, y, pitch of the floating base' if want == 3 else 'the joint angle'}), "
                            f"got {_shown.repr(coords)}")
        for c in coords:
            _symbol(where, "coordinates", _name(where, {"coordinates": c}, "coordinates", coordinates))
        if parent == "ground":
            if segments:
                raise SpecError(f"{where}: field 'parent' = 'ground' is allowed only for the first segment")
            if "attach" in seg:
                raise SpecError(f"{where}: field 'attach' does not apply to the floating base (parent = 'ground')")
            attach = "origin"
        else:
            attach = _require(where, seg, "attach", str)
            if attach not in _ATTACH:
                raise SpecError(f"{where}: field 'attach' must be one of {_ATTACH}, got {_shown.repr(attach)}")
        if attach != "point" and "joint_position" in seg:
            raise SpecError(f"{where}: field 'joint_position' applies only with attach = 'point'")
        joint_position = _pair(where, seg, "joint_position") if attach == "point" else None
        raw_contacts = seg.get("contact", [])
        if not isinstance(raw_contacts, list):
            raise SpecError(f"{where}: field 'contact' must hold [[segment.contact]] tables, "
                            f"got {_shown.repr(raw_contacts)}")
        contacts = []
        for j, con in enumerate(raw_contacts):
            cw = f"{where}: [[segment.contact]] #{j + 1}"
            con = _table(cw, con)
            cname = _name(cw, con, "name", names)
            cw = f"{where}: contact '{cname}'"
            _known(cw, con, "contact")
            contacts.append(Contact(cname, _pair(cw, con, "position"), _positive(cw, con, "radius")))
        mass_fraction = _positive(where, seg, "mass_fraction")
        if mass_fraction > 1:
            raise SpecError(f"{where}: field 'mass_fraction' is a fraction of body_mass_kg: at most 1, "
                            f"got {seg['mass_fraction']!r}")
        segments.append(Segment(
            name=seg_name, parent=parent, attach=attach, coordinates=tuple(coords),
            mass_fraction=mass_fraction,
            length_fraction=_positive(where, seg, "length_fraction"),
            com=_pair(where, seg, "com"),
            gyration_fraction=_positive(where, seg, "gyration_fraction"),
            contacts=tuple(contacts),
            joint_position=joint_position,
        ))
    if not segments[0].is_base:
        raise SpecError(f"{source}: segment '{segments[0].name}': the first segment must have parent = 'ground'")
    total = sum(s.mass_fraction for s in segments)
    if total > 1 + 1e-9:
        raise SpecError(f"{source}: [[segment]]: field 'mass_fraction' sums to {total:.6g} over the segments; "
                        "they are fractions of body_mass_kg, so at most 1")

    where = f"{source}: [actuation]"
    actuation = _table(where, raw.get("actuation", {}))
    _known(where, actuation, "actuation")
    joints = [s.coordinates[0] for s in segments[1:]]
    torques = _name_list(where, actuation, "joint_torques", joints, "joint coordinates", "joint coordinate",
                         "joints", "joint")
    pushed = _name_list(where, actuation, "external_forces", [seg.name for seg in segments], "segment names",
                        "segment", "segments", "segment")
    _no_clashes(source, segments, torques, pushed)

    where = f"{source}: [model]"
    return ModelSpec(
        name=name,
        description=_text(where, model, "description"),
        citation=_text(where, model, "citation"),
        body_mass_kg=_positive(where, model, "body_mass_kg"),
        height_m=_positive(where, model, "height_m"),
        gravity_m_s2=_positive(where, model, "gravity_m_s2"),
        segments=tuple(segments),
        joint_torques=torques,
        external_forces=pushed,
        source=source,
        raw=raw,
    )


def _name_list(where: str, table: dict, key: str, allowed: list, listing: str, item: str, plural: str, one: str) -> tuple:
    """table[key] as a tuple of distinct names out of `allowed` (default: none), or a SpecError
    naming the field: not a list, a name not allowed, a name twice."""
    names = table.get(key, [])
    if not isinstance(names, list):
        raise SpecError(f"{where}: field '{key}' must be a list of {listing}, got {_shown.repr(names)}")
    names = tuple(names)
    for n in names:
        if not isinstance(n, str) or n not in allowed:
            raise SpecError(f"{where}: field '{key}' names {_shown.repr(n)}, which is not a {item} "
                            f"({plural}: {allowed})")
    if len(set(names)) != len(names):
        raise SpecError(f"{where}: field '{key}' lists a {one} twice: {list(names)}")
    return names


def c_symbols(segments, torques, pushed=()) -> list[tuple[str, str, str]]:
    """(name, the field it comes from, what it is) of every symbol derive.py puts into the C."""
    out = [("g", "[model]: field 'gravity_m_s2'", "the gravitational acceleration")]
    for s in segments:
        where = f"segment '{s.name}': field 'name'"
        quantities = ["m", "l", "I", "com_x", "com_y"] + (["joint_x", "joint_y"] if s.attach == "point" else [])
        out += [(f"{q}_{s.name}", where, f"a parameter of segment '{s.name}'") for q in quantities]
        where = f"segment '{s.name}': field 'coordinates'"
        for c in s.coordinates:
            out += [(c, where, f"coordinate '{c}'"), (f"{c}_rate", where, f"the rate of coordinate '{c}'"),
                    (f"{c}_accel", where, f"the acceleration of coordinate '{c}' (the analytic Jacobian's)")]
            if c in torques:
                out.append((f"tau_{c}", "[actuation]: field 'joint_torques'", f"the torque of joint '{c}'"))
        for con in s.contacts:
            where = f"segment '{s.name}': contact '{con.name}': field 'name'"
            out += [(f"{con.name}_{q}", where, f"a parameter or input of contact '{con.name}'")
                    for q in ("x", "y", "radius", "fx", "fy", "mz")]
        if s.name in pushed:
            out += [(f"ext_{s.name}_{q}", "[actuation]: field 'external_forces'",
                     f"the external force on segment '{s.name}'") for q in ("fx", "fy")]
    return out


def point_names(segments) -> list[tuple[str, str, str]]:
    """(name, field, what) of the named points derive.py outputs: base points, joints off the origin, contacts."""
    out = [(p, f"segment '{segments[0].name}'", what) for p, what in _BASE_POINTS.items()]
    for s in segments[1:]:
        if s.attach != "origin":
            out.append((s.coordinates[0], f"segment '{s.name}': field 'coordinates'", f"the {s.coordinates[0]} joint"))
    out += [(con.name, f"segment '{s.name}': contact '{con.name}': field 'name'", f"contact '{con.name}'")
            for s in segments for con in s.contacts]
    return out


def _no_clashes(source: str, segments, torques, pushed=()) -> None:
    # A clash would silently merge two quantities into one sympy symbol, or redeclare a C local.
    for names, kind in ((c_symbols(segments, torques, pushed), "symbol"), (point_names(segments), "point")):
        first: dict[str, str] = {}
        for name, where, what in names:
            key = name.upper()  # the header's index macros are upper case: I_x and i_x would clash there
            if key in first:
                raise SpecError(f"{source}: {where}: {what} would be the {kind} {name!r} of the generated "
                                f"model, which is already {first[key]}")
            first[key] = what
