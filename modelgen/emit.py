"""Emit a derivation as C (header + source, CSE'd), a Cython wrapper and a manifest.

Determinism: output depends only on the spec and the pinned sympy version. No timestamps, no
absolute paths; CSE runs with canonical ordering and `python -m modelgen` fixes PYTHONHASHSEED.
"""
from __future__ import annotations

import hashlib
import json
import os
import shutil
from pathlib import Path

import sympy as sm
from sympy.printing.c import C99CodePrinter

from . import SYMPY_VERSION
from .derive import Derivation

GENERATOR_VERSION = 2
# The fields by which a manifest.json is recognised as one this generator wrote.
_MANIFEST_FIELDS = ("model", "spec", "spec_sha256", "sympy_version", "generator_version", "files")


class OutputFolderError(ValueError):
    """The model's output folder holds something modelgen did not write; nothing was changed."""


def check_output(out_dir: Path, name: str) -> None:
    """Refuse unless out_dir/<name> is absent, empty, or modelgen's own output, which emit replaces.

    Its own output is a folder whose manifest.json names this model and lists every other file in it:
    replacing it loses nothing, while a folder that merely has the model's name may be anyone's.
    """
    target = Path(out_dir) / name
    advice = "move it away or choose another output folder (--out)"
    if not target.exists() and not target.is_symlink():
        return
    if target.is_symlink() or not target.is_dir():
        raise OutputFolderError(f"{target} is not a folder that modelgen wrote, and modelgen would replace it "
                                f"with the model {name!r}: {advice}")
    entries = sorted(p.name for p in target.iterdir())
    if not entries:
        return
    try:
        manifest = json.loads((target / "manifest.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        manifest = None
    if not (isinstance(manifest, dict) and all(k in manifest for k in _MANIFEST_FIELDS)
            and manifest["model"] == name and isinstance(manifest["files"], dict)):
        raise OutputFolderError(f"{target} is not modelgen output (it has no modelgen manifest.json for "
                                f"{name!r}), and modelgen would replace it: {advice}")
    stray = [e for e in entries if e != "manifest.json" and e not in manifest["files"]]
    if stray:
        raise OutputFolderError(f"{target} holds {stray[0]!r}, which modelgen did not write, and modelgen "
                                f"would replace the folder: {advice}")


class _Printer(C99CodePrinter):
    """C99 with small integer powers as products: exact, and no libm call in the hot path."""

    def _print_Pow(self, expr):
        base, exp = expr.args
        if exp.is_Integer and 2 <= int(exp) <= 4:
            b = self.parenthesize(base, 100)
            return "(" + "*".join([b] * int(exp)) + ")"
        if exp.is_Integer and -4 <= int(exp) <= -1:
            b = self.parenthesize(base, 100)
            return "(1.0/(" + "*".join([b] * -int(exp)) + "))"
        return super()._print_Pow(expr)


def _c(expr) -> str:
    return _Printer().doprint(expr)


def _cse_block(assignments: list[tuple[str, sm.Expr]], prefix: str) -> list[str]:
    """C lines computing `lvalue = expr` for each assignment, with shared subexpressions once."""
    exprs = [sm.sympify(e) for _, e in assignments]
    replacements, reduced = sm.cse(exprs, symbols=sm.numbered_symbols(prefix),
                                   order="canonical")  # no "basic" opts: fewer ops, 10x faster
    lines = [f"    const double {sym} = {_c(e)};" for sym, e in replacements]
    lines += [f"    {lv} = {_c(e)};" for (lv, _), e in zip(assignments, reduced)]
    return lines


def _unpack(symbols_used: set[str], arrays: list[tuple[str, list[str]]]) -> list[str]:
    """`const double name = array[i];` for every symbol the function actually uses."""
    lines = []
    for array, names in arrays:
        for i, n in enumerate(names):
            if n in symbols_used:
                lines.append(f"    const double {n} = {array}[{i}];")
    return lines


def _free_names(exprs) -> set[str]:
    out: set[str] = set()
    for e in exprs:
        out |= {s.name for s in sm.sympify(e).free_symbols}
    return out


SOLVERS = ("unrolled", "loop")  # measured by `python -m modelgen.bench`: unrolled is the default


class Emitter:
    def __init__(self, d: Derivation, solve: str = "unrolled"):
        if solve not in SOLVERS:
            raise ValueError(f"solve must be one of {SOLVERS}, got {solve!r}")
        self.solve = solve
        self.d = d
        self.name = d.spec.name
        self.NAME = d.spec.name.upper()
        self.nq = len(d.coordinates)
        self.state_names = [s.name for s in d.states]
        self.param_names = [p.name for p in d.parameters]
        self.input_names = [i.name for i in d.inputs]
        self.q_names = self.state_names[: self.nq]
        self.u_names = self.state_names[self.nq:]

    # -- pieces of C ------------------------------------------------------------------------
    def _function(self, signature: str, assignments, arrays, prefix="w", pre=(), post=()) -> str:
        used = _free_names([e for _, e in assignments])
        body = _unpack(used, arrays) + list(pre) + _cse_block(assignments, prefix) + list(post)
        return signature + "\n{\n" + "\n".join(body) + "\n}\n"

    def _x_arrays(self):
        return [("x", self.state_names), ("p", self.param_names)]

    def dynamics_c(self) -> str:
        d, n = self.d, self.nq
        assign = []
        for i in range(n):
            for j in range(i, n):
                assign.append((f"mass_matrix[{i * n + j}]", d.mass_matrix[i, j]))
        assign += [(f"forcing[{i}]", d.forcing[i]) for i in range(n)]
        mirror = [f"    mass_matrix[{j * n + i}] = mass_matrix[{i * n + j}];"
                  for i in range(n) for j in range(i + 1, n)]
        return self._function(
            f"void {self.name}_dynamics(const double *x, const double *inputs, const double *p,\n"
            f"    double *mass_matrix, double *forcing)",
            assign, self._x_arrays() + [("inputs", self.input_names)], post=mirror)

    def contacts_c(self) -> str:
        d, n = self.d, self.nq
        assign = []
        for c in range(len(d.contact_names)):
            row = [d.contact_position[c, 0], d.contact_position[c, 1], d.contact_velocity[c, 0],
                   d.contact_velocity[c, 1], d.contact_angle[c], d.contact_rate[c]]
            assign += [(f"kinematics[{c * 6 + k}]", e) for k, e in enumerate(row)]
        kin = self._function(
            f"void {self.name}_contact_kinematics(const double *x, const double *p, double *kinematics)",
            assign, self._x_arrays())
        jac = [(f"jacobian[{r * n + j}]", d.contact_jacobian[r, j])
               for r in range(d.contact_jacobian.shape[0]) for j in range(n)]
        jacf = self._function(
            f"void {self.name}_contact_jacobian(const double *x, const double *p, double *jacobian)",
            jac, self._x_arrays())
        return kin + "\n" + jacf

    def jacobians_c(self) -> str:
        d, n, nx, ni = self.d, self.nq, 2 * self.nq, len(self.input_names)
        assign = [(f"residual_x[{i * nx + j}]", d.residual_jacobian[i, j]) for i in range(n) for j in range(nx)]
        assign += [(f"forcing_inputs[{i * ni + j}]", d.input_jacobian[i, j]) for i in range(n) for j in range(ni)]
        dyn = self._function(
            f"void {self.name}_dynamics_jacobian(const double *x, const double *inputs, const double *accel,\n"
            f"    const double *p, double *residual_x, double *forcing_inputs)",
            assign, self._x_arrays() + [("inputs", self.input_names), ("accel", [a.name for a in d.accelerations])])
        rows = d.kinematics_jacobian.shape[0]
        kin = self._function(
            f"void {self.name}_contact_kinematics_jacobian(const double *x, const double *p, double *jacobian)",
            [(f"jacobian[{r * nx + j}]", d.kinematics_jacobian[r, j]) for r in range(rows) for j in range(nx)],
            self._x_arrays())
        rows = d.points_jacobian.shape[0]
        pts = self._function(
            f"void {self.name}_points_jacobian(const double *x, const double *p, double *jacobian)",
            [(f"jacobian[{r * n + j}]", d.points_jacobian[r, j]) for r in range(rows) for j in range(n)],
            self._x_arrays())
        return dyn + "\n" + kin + "\n" + pts

    def energy_c(self) -> str:
        assign = [("energy[0]", self.d.energy[0]), ("energy[1]", self.d.energy[1])]
        return self._function(f"void {self.name}_energy(const double *x, const double *p, double *energy)",
                              assign, self._x_arrays())

    def points_c(self) -> str:
        d = self.d
        assign = [(f"points[{2 * i + k}]", d.points[i, k]) for i in range(len(d.point_names)) for k in (0, 1)]
        return self._function(f"void {self.name}_points(const double *x, const double *p, double *points)",
                              assign, self._x_arrays())

    def solve_c(self) -> str:
        body = self._solve_unrolled() if self.solve == "unrolled" else self._solve_loop()
        N = f"{self.NAME}_NQ"
        return body + f"""
int {self.name}_rhs(double t, const double *x, const double *inputs, const double *p, double *xdot)
{{
    double mass_matrix[{N} * {N}];
    double accel[{N}];
    (void)t;
    {self.name}_dynamics(x, inputs, p, mass_matrix, accel);
    int status = {self.name}_solve_spd(mass_matrix, accel);
    for (int i = 0; i < {N}; ++i) {{
        xdot[i] = x[{N} + i];
        xdot[{N} + i] = accel[i];
    }}
    return status;
}}
"""

    def _solve_loop(self) -> str:
        # Dense LDL^T with compile-time bounds: no square roots.
        N = f"{self.NAME}_NQ"
        return f"""\
/* Solve M a = f in place for symmetric positive definite M (row-major, lower triangle used):
   dense LDL^T. Returns 0, or the 1-based index of the pivot where M is not positive definite. */
static int {self.name}_solve_spd(double *M, double *f)
{{
    for (int j = 0; j < {N}; ++j) {{
        double d = M[j * {N} + j];
        for (int k = 0; k < j; ++k)
            d -= M[j * {N} + k] * M[j * {N} + k] * M[k * {N} + k];
        if (!(d > 0.0))
            return j + 1;
        M[j * {N} + j] = d;
        for (int i = j + 1; i < {N}; ++i) {{
            double s = M[i * {N} + j];
            for (int k = 0; k < j; ++k)
                s -= M[i * {N} + k] * M[j * {N} + k] * M[k * {N} + k];
            M[i * {N} + j] = s / d;
        }}
    }}
    for (int i = 0; i < {N}; ++i)
        for (int k = 0; k < i; ++k)
            f[i] -= M[i * {N} + k] * f[k];
    for (int i = 0; i < {N}; ++i)
        f[i] /= M[i * {N} + i];
    for (int i = {N} - 1; i >= 0; --i)
        for (int k = i + 1; k < {N}; ++k)
            f[i] -= M[k * {N} + i] * f[k];
    return 0;
}}
"""

    def _solve_unrolled(self) -> str:
        """Straight-line LDL^T that skips the mass matrix's structural zeros.

        A tree's mass matrix has a zero wherever two coordinates lie on different branches (left and
        right leg). Eliminating leaves first (the reverse of the coordinate order, which lists
        parents before children) creates no fill-in, so only the nonzeros are ever touched.
        """
        n, M = self.nq, self.d.mass_matrix
        order = list(range(n))[::-1]  # position k in the factorization holds coordinate order[k]
        nz = {(i, j): M[order[i], order[j]] != 0 for i in range(n) for j in range(n)}
        lines = []
        for j in range(n):  # symbolic fill: L_ij != 0 if A_ij != 0 or L_ik L_jk != 0 for some k < j
            for i in range(j + 1, n):
                nz[i, j] = nz[i, j] or any(nz[i, k] and nz[j, k] for k in range(j))

        def a(i, j):
            r, c = sorted((order[i], order[j]), reverse=True)  # lower triangle of M
            return f"M[{r * n + c}]"

        for j in range(n):
            ks = [k for k in range(j) if nz[j, k]]
            for k in ks:
                lines.append(f"    const double v{j}_{k} = L{j}_{k} * D{k};")
            d = " - ".join([a(j, j)] + [f"L{j}_{k} * v{j}_{k}" for k in ks])
            lines.append(f"    const double D{j} = {d};")
            lines.append(f"    if (!(D{j} > 0.0))\n        return {order[j] + 1};")
            lines.append(f"    const double invD{j} = 1.0 / D{j};")
            for i in range(j + 1, n):
                if nz[i, j]:
                    terms = [f"L{i}_{k} * v{j}_{k}" for k in ks if nz[i, k]]
                    s = " - ".join([a(i, j)] + terms)
                    lines.append(f"    const double L{i}_{j} = ({s}) * invD{j};")
        for i in range(n):  # forward substitution, then the diagonal
            terms = [f"L{i}_{k} * y{k}" for k in range(i) if nz[i, k]]
            lines.append(f"    const double y{i} = " + " - ".join([f"f[{order[i]}]"] + terms) + ";")
        for i in range(n):
            lines.append(f"    const double z{i} = y{i} * invD{i};")
        for i in reversed(range(n)):  # back substitution, written straight into f
            terms = [f"L{k}_{i} * a{k}" for k in range(i + 1, n) if nz[k, i]]
            lines.append(f"    const double a{i} = " + " - ".join([f"z{i}"] + terms) + ";")
            lines.append(f"    f[{order[i]}] = a{i};")
        return (f"/* Solve M a = f in place for symmetric positive definite M (row-major, lower triangle\n"
                f"   used): LDL^T unrolled over the structural nonzeros, leaves eliminated first (no fill-in).\n"
                f"   Returns 0, or the 1-based index of a coordinate whose pivot is not positive. */\n"
                f"static int {self.name}_solve_spd(const double *M, double *f)\n{{\n"
                + "\n".join(lines) + "\n    return 0;\n}\n")

    # -- files ------------------------------------------------------------------------------
    def header(self) -> str:
        d, P = self.d, self.NAME
        lines = [
            f"/* {self.name}.h: generated by modelgen from {Path(d.spec.source).name}; do not edit. */",
            f"/* {d.spec.description} */",
            f"#ifndef {P}_H", f"#define {P}_H", "",
            '#include "gaitsim_model.h"  /* gaitsim/include: the model table type */', "",
            f"#define {P}_NQ {self.nq}",
            f"#define {P}_NX {len(self.state_names)}",
            f"#define {P}_NINPUT {len(self.input_names)}",
            f"#define {P}_NPARAM {len(self.param_names)}",
            f"#define {P}_NCONTACT {len(d.contact_names)}",
            f"#define {P}_NPOINT {len(d.point_names)}",
            f"#define {P}_NKIN 6  /* per contact: x, y, vx, vy, segment angle, segment angular rate */",
            "",
            "/* State x: coordinates, then their rates (units in the manifest). */",
        ]
        lines += [f"#define {P}_X_{n.upper()} {i}" for i, n in enumerate(self.state_names)]
        lines += ["", "/* Inputs, segment by segment: external forces (fx, fy at the COM), joint torques, then per contact "
                  "fx, fy (at the sphere centre) and mz. */"]
        lines += [f"#define {P}_IN_{n.upper()} {i}" for i, n in enumerate(self.input_names)]
        lines += ["", "/* Parameters p. */"]
        lines += [f"#define {P}_P_{n.upper()} {i}" for i, n in enumerate(self.param_names)]
        lines += ["", "/* Contacts (rows of the kinematics and Jacobian outputs). */"]
        lines += [f"#define {P}_C_{n.upper()} {i}" for i, n in enumerate(d.contact_names)]
        lines += ["", "/* Points (x, y pairs of the points output). */"]
        lines += [f"#define {P}_PT_{n.upper()} {i}" for i, n in enumerate(d.point_names)]
        n = f"{P}_NQ"
        lines += ["", f"""\
/* Mass matrix (NQ*NQ, row-major, symmetric) and forcing (NQ) with M(q) u' = f(q, u, inputs). */
void {self.name}_dynamics(const double *x, const double *inputs, const double *p,
    double *mass_matrix, double *forcing);
/* x' = f(t, x, inputs, p). Returns 0, or k > 0 if the mass matrix is not positive definite
   (bad parameters) at pivot k; xdot is then not meaningful. t is unused (autonomous model). */
int {self.name}_rhs(double t, const double *x, const double *inputs, const double *p, double *xdot);
/* Per contact, {P}_NKIN values: centre x, y, vx, vy; angle and angular rate of its segment. */
void {self.name}_contact_kinematics(const double *x, const double *p, double *kinematics);
/* Per contact, 3 rows of {n} (x, y, rotation): [vx, vy, omega] = J u. */
void {self.name}_contact_jacobian(const double *x, const double *p, double *jacobian);
/* The analytic Jacobian's pieces: d(f - M a)/dx (NQ x NX, row-major) at fixed accelerations a and
   inputs, and df/d inputs (NQ x NINPUT); then du'/dx = M^-1 (residual_x + forcing_inputs d inputs/dx)
   at a = u'. */
void {self.name}_dynamics_jacobian(const double *x, const double *inputs, const double *accel,
    const double *p, double *residual_x, double *forcing_inputs);
/* d(contact kinematics)/dx: {P}_NCONTACT * {P}_NKIN rows of {P}_NX, in contact_kinematics' order. */
void {self.name}_contact_kinematics_jacobian(const double *x, const double *p, double *jacobian);
/* d(points)/dq: 2 * {P}_NPOINT rows (x, y per point) of {P}_NQ. */
void {self.name}_points_jacobian(const double *x, const double *p, double *jacobian);
/* Kinetic and potential (gravity, zero at y = 0) energy. */
void {self.name}_energy(const double *x, const double *p, double *energy);
/* Named points (joints, contact centres, whole-body COM) as x, y pairs; uses coordinates only. */
void {self.name}_points(const double *x, const double *p, double *points);
/* The layouts (states, inputs, parameters with units and default ratios, contacts, points) as JSON. */
const char *{self.name}_metadata(void);
/* All of the above as one table, for the integrator and the Python face. */
extern const gs_model {self.name}_model;

#endif
"""]
        return "\n".join(lines)

    def source(self) -> str:
        parts = [
            f"/* {self.name}.c: generated by modelgen from {Path(self.d.spec.source).name}; do not edit. */",
            "#include <math.h>",
            f'#include "{self.name}.h"', "",
            self.dynamics_c(), self.solve_c(), self.contacts_c(), self.jacobians_c(), self.energy_c(), self.points_c(),
            self.metadata_c(), self.model_table_c(),
        ]
        return "\n".join(parts)

    def metadata(self) -> dict:
        d = self.d
        return {
            "model": self.name,
            "description": d.spec.description,
            "citation": d.spec.citation,
            "defaults": {"body_mass_kg": d.spec.body_mass_kg, "height_m": d.spec.height_m},
            "states": [q.__dict__ for q in d.states],
            "inputs": [q.__dict__ for q in d.inputs],
            "parameters": [
                {**q.__dict__, "default_multiplier": mult, "default_of": of}
                for q, (_, mult, of) in zip(d.parameters, d.parameter_defaults)
            ],
            "contacts": [{"name": n, "segment": seg.name} for n, (seg, _) in zip(d.contact_names, d.spec.contacts)],
            "points": d.point_names,
            "segments": [{"name": s.name, "parent": s.parent, "attach": s.attach,
                          "coordinates": list(s.coordinates)} for s in d.spec.segments],
        }

    def metadata_c(self) -> str:
        text = json.dumps(self.metadata(), sort_keys=True, indent=1)
        # One string literal, a JSON line per C line; json.dumps escapes every non-ASCII character.
        literal = "\n".join("    " + json.dumps(line + "\n") for line in text.splitlines())
        return (f"/* Names, units and default ratios of every layout, as JSON. */\n"
                f"const char *{self.name}_metadata(void)\n{{\n    return\n{literal};\n}}\n")

    def model_table_c(self) -> str:
        n, P = self.name, self.NAME
        return f"""\
const gs_model {n}_model = {{
    GS_MODEL_ABI, "{n}", {P}_NQ, {P}_NX, {P}_NINPUT, {P}_NPARAM, {P}_NCONTACT, {P}_NPOINT, {P}_NKIN,
    {n}_dynamics, {n}_rhs, {n}_contact_kinematics, {n}_contact_jacobian, {n}_energy, {n}_points,
    {n}_metadata, {n}_dynamics_jacobian, {n}_contact_kinematics_jacobian,
    {n}_points_jacobian,
}};
"""

    def module_c(self) -> str:
        template = (Path(__file__).parent / "templates" / "module.c").read_text(encoding="utf-8")
        return template.replace("@NAME@", self.name)


def glossary(em: Emitter) -> str:
    d = em.d
    rows = ["| symbol | unit | meaning |", "|---|---|---|"]
    group = lambda title, qs: [f"| **{title}** | | |"] + [f"| `{q.name}` | {q.unit} | {q.description} |" for q in qs]
    rows += group("state", d.states) + group("input", d.inputs) + group("parameter", d.parameters)
    return (f"# Glossary of the `{em.name}` model\n\n"
            f"Generated by modelgen from `{Path(d.spec.source).name}`; do not edit. Symbols are the names used in\n"
            f"the generated C (`{em.name}.c`), the header's index macros (`{em.NAME}_X_*`, `{em.NAME}_IN_*`,\n"
            f"`{em.NAME}_P_*`) and the Python layouts (`Model.state_names`, ...).\n\n"
            "Conventions: x forward, y up, angles counter-clockwise positive. `trunk_pitch` is the HAT's\n"
            "absolute angle from upright (+ = leaning back); hip + = flexion; knee + = extension, so knee\n"
            "flexion is negative; ankle + = dorsiflexion. Segment frames: HAT axis +y from the hip; leg\n"
            "segments axis -y from the proximal joint; foot x along the sole from the ankle.\n\n"
            + "\n".join(rows) + "\n")


def emit(d: Derivation, out_dir: Path, spec_rel: str, solve: str = "unrolled") -> dict[str, str]:
    """Write the model's files into out_dir/<name>/ and return {relative path: sha256}.

    An existing out_dir/<name>/ is replaced only if it is empty or modelgen's own output (see
    check_output); otherwise OutputFolderError, and nothing is touched.
    """
    em = Emitter(d, solve)
    target = Path(out_dir) / em.name
    check_output(out_dir, em.name)
    files = {
        f"{em.name}.h": em.header(),
        f"{em.name}.c": em.source(),
        f"_{em.name}_module.c": em.module_c(),
        "GLOSSARY.md": glossary(em),
    }
    hashes = {name: hashlib.sha256(text.encode()).hexdigest() for name, text in files.items()}
    manifest = {
        "model": em.name,
        "spec": spec_rel,
        "spec_sha256": d.spec.sha256,
        "sympy_version": sm.__version__,
        "sympy_pinned": SYMPY_VERSION,
        "generator_version": GENERATOR_VERSION,
        "mass_matrix_solve": solve,
        "files": hashes,
    }
    files["manifest.json"] = json.dumps(manifest, indent=2, sort_keys=True) + "\n"
    # Written beside the target and renamed into place, the manifest last: a crash mid-write leaves the
    # previous model whole (and a staging folder that the next run removes), never half a model.
    staging = target.parent / f".{em.name}.partial-{os.getpid()}"
    if staging.exists():
        shutil.rmtree(staging)
    staging.mkdir(parents=True)
    try:
        for name, text in files.items():
            (staging / name).write_text(text, encoding="utf-8")
        old = target.parent / f".{em.name}.old-{os.getpid()}"
        if target.exists():  # a file the generator no longer writes must not linger
            os.rename(target, old)
        os.rename(staging, target)
        shutil.rmtree(old, ignore_errors=True)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return hashes
