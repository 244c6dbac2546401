"""The sympy-side peers of `gaitsim bench` (run as a subprocess: they need sympy and PyDy).

Mode "drop" (`gaitsim bench drop`): PyDy's Cython right-hand side fed to scipy LSODA, see drop_peer;
mode "drop-symbolic": the same with the contact forces inside the symbolic equations, see
drop_peer_symbolic.
Default mode (`gaitsim bench kernels`):

`python -m modelgen.bench` reads {"x", "inputs", "params"} as JSON on stdin and prints JSON:
the time to derive, emit and compile our kernels; the same equations through PyDy's Cython code
generator (generate_ode_function(..., generator='cython')), its generate+compile time, the cost of
one call of its right-hand side from Python, and its value at the given state for an agreement check.
"""
from __future__ import annotations

import json
import sys
import tempfile
import time
import timeit
from pathlib import Path

import numpy as np


def _median_call_us(fn, number: int, repeats: int = 7) -> float:
    return float(np.median(timeit.repeat(fn, number=number, repeat=repeats)) / number * 1e6)


# Times the C right-hand side of one emitted variant at the benchmark state, from C.
_HARNESS = r"""
#include <stdio.h>
#include <time.h>
#include "@NAME@.h"
static const double x0[] = {@X@}, inputs[] = {@INPUTS@}, p[] = {@PARAMS@};
int main(void)
{
    double x[@UNAME@_NX], xdot[@UNAME@_NX] = {0};
    struct timespec a, b;
    double best = 1e30;
    for (int i = 0; i < @UNAME@_NX; ++i) x[i] = x0[i];
    for (int r = 0; r < 7; ++r) {
        clock_gettime(CLOCK_MONOTONIC, &a);
        for (long k = 0; k < 200000; ++k) {
            x[@UNAME@_NQ] += 1e-12 * xdot[@UNAME@_NQ];
            @NAME@_rhs(0.0, x, inputs, p, xdot);
        }
        clock_gettime(CLOCK_MONOTONIC, &b);
        double us = ((b.tv_sec - a.tv_sec) + 1e-9 * (b.tv_nsec - a.tv_nsec)) / 200000 * 1e6;
        if (us < best) best = us;
    }
    printf("%.6f\n", best);
    return 0;
}
"""


def time_variant_c(model_dir: Path, request: dict) -> float:
    """Best-of-7 mean cost (µs) of one right-hand side of the emitted model in model_dir, from C."""
    import subprocess
    import sysconfig

    from .build import CFLAGS, GAITSIM_INCLUDE

    name = model_dir.name
    fmt = lambda v: ", ".join(repr(float(a)) for a in v)
    src = (_HARNESS.replace("@NAME@", name).replace("@UNAME@", name.upper())
           .replace("@X@", fmt(request["x"])).replace("@INPUTS@", fmt(request["inputs"]))
           .replace("@PARAMS@", fmt(request["params"])))
    (model_dir / "harness.c").write_text(src)
    exe = model_dir / "harness"
    cc = (sysconfig.get_config_var("CC") or "gcc").split()
    subprocess.run([*cc, *CFLAGS, f"-I{model_dir}", f"-I{GAITSIM_INCLUDE}", str(model_dir / "harness.c"),
                    str(model_dir / f"{name}.c"), "-o", str(exe), "-lm"], check=True, capture_output=True)
    return float(subprocess.run([str(exe)], check=True, capture_output=True, text=True).stdout)


def _symbolic_solve(d, seconds: float) -> dict:
    """Try sympy's LUsolve of M(q) a = f(q, u) in a child process; report if it finishes in time."""
    import multiprocessing as mp

    def work(queue):
        t = time.perf_counter()
        a = d.mass_matrix.LUsolve(d.forcing)
        queue.put({"seconds": time.perf_counter() - t, "ops": int(sum(e.count_ops() for e in a))})

    queue = mp.get_context("fork").Queue()
    proc = mp.get_context("fork").Process(target=work, args=(queue,))
    proc.start()
    proc.join(seconds)
    if proc.is_alive():
        proc.kill()
        proc.join()
        return {"finished": False, "limit_s": seconds}
    return {"finished": True, **queue.get()}


def drop_peer(request: dict) -> dict:
    """The pipeline users run today: PyDy's Cython right-hand side, contact kinematics from sympy's
    lambdify, the same IMPACT + Coulomb laws and passive joints in numpy, fed to scipy's LSODA.

    Every quantity comes from the request (parameters, contact settings, rest pose, initial state),
    so it integrates the same system as gaitsim's backends; the trajectories go to an .npz file.
    """
    import sympy as sm
    from pydy.codegen.ode_function_generators import generate_ode_function

    from .derive import derive
    from .spec import SPECS_DIR, load_spec

    d = derive(load_spec(SPECS_DIR / "gait2d.toml"))
    constants = [sm.Symbol(q.name, real=True) for q in d.parameters]
    specifieds = [sm.Symbol(q.name, real=True) for q in d.inputs]
    with tempfile.TemporaryDirectory() as tmp:
        pydy_rhs = generate_ode_function(d.forcing, d.coordinates, d.speeds, constants, mass_matrix=d.mass_matrix,
                                         coordinate_derivatives=sm.Matrix(d.speeds), specifieds=specifieds,
                                         generator="cython", constants_arg_type="array",
                                         specifieds_arg_type="array", tmp_dir=tmp)
    args = d.coordinates + d.speeds + constants
    kinematics = sm.lambdify(args, [d.contact_position, d.contact_velocity, d.contact_rate], "numpy", cse=True)

    p = np.array(request["params"])
    names = [q.name for q in d.parameters]
    inputs_names = [q.name for q in d.inputs]
    contacts = d.contact_names
    radius = np.array([p[names.index(f"{c}_radius")] for c in contacts])
    fx_index = np.array([inputs_names.index(f"{c}_fx") for c in contacts])
    joint_index = [(i, inputs_names.index(f"tau_{c.name}")) for i, c in enumerate(d.coordinates)
                   if f"tau_{c.name}" in inputs_names]
    imp, cou, pj = request["impact"], request["coulomb"], request["passive_joints"]
    rest = np.array(request["joint_rest"])
    nq = len(d.coordinates)

    def step(x, x0, h0, x1, h1):
        dd = np.clip((x - x0) / (x1 - x0), 0.0, 1.0)
        return h0 + (h1 - h0) * dd * dd * (3 - 2 * dd)

    def rhs(t, x):
        pos, vel, omega = kinematics(*x, *p)
        pos, vel, omega = np.asarray(pos), np.asarray(vel), np.asarray(omega).ravel()
        pen = radius - pos[:, 1]
        rate = -vel[:, 1]
        fn = np.where(pen > 0, imp["k"] * np.clip(pen, 0, None) ** imp["e"]
                      + step(pen, 0.0, 0.0, imp["d_max"], imp["c_max"]) * rate, 0.0)
        fn = np.maximum(fn, 0.0)
        slip = vel[:, 0] + omega * radius
        speed = np.abs(slip)
        mu = np.where(speed <= cou["v_s"], step(slip, -cou["v_s"], cou["mu_s"], cou["v_s"], -cou["mu_s"]),
                      np.where(speed < cou["v_d"], -np.sign(slip) * step(speed, cou["v_s"], cou["mu_s"], cou["v_d"],
                                                                           cou["mu_d"]),
                               -np.sign(slip) * cou["mu_d"]))
        ft = mu * fn
        r = np.zeros(len(inputs_names))
        r[fx_index], r[fx_index + 1], r[fx_index + 2] = ft, fn, radius * ft
        for i, k in joint_index:
            r[k] = -pj["stiffness"] * (x[i] - rest[i]) - pj["damping"] * x[nq + i]
        return pydy_rhs(x, t, r, p)

    return _race_lsoda(rhs, request)


def _sym_step(x, x0, h0, x1, h1):
    """The cubic STEP of gaitsim_contact.h as a sympy expression."""
    import sympy as sm

    s = sm.Min(sm.Max((x - x0) / (x1 - x0), 0), 1)
    return h0 + (h1 - h0) * s**2 * (3 - 2 * s)


def drop_peer_symbolic(request: dict) -> dict:
    """The peer as its best users build it (pygait2d's way): the contact forces (the same IMPACT and
    Coulomb laws) and the passive joints written into the symbolic equations, so that PyDy's Cython
    generator emits one right-hand side of the state alone, fed to scipy's LSODA. The request's
    numbers (laws, rest pose) enter as constants of the expressions, the parameters as PyDy's."""
    import sympy as sm
    from pydy.codegen.ode_function_generators import generate_ode_function

    from .derive import derive
    from .spec import SPECS_DIR, load_spec

    t0 = time.perf_counter()
    d = derive(load_spec(SPECS_DIR / "gait2d.toml"))
    constants = [sm.Symbol(q.name, real=True) for q in d.parameters]
    by_name = {c.name: c for c in constants}
    imp, cou, pj = request["impact"], request["coulomb"], request["passive_joints"]
    rest = request["joint_rest"]
    inputs = {q.name: sm.Symbol(q.name, real=True) for q in d.inputs}
    replace = {q: sm.Integer(0) for q in inputs.values()}  # no torque, no push: only what the drop has
    for i, c in enumerate(d.contact_names):
        radius = by_name[f"{c}_radius"]
        pen = radius - d.contact_position[i, 1]
        rate = -d.contact_velocity[i, 1]
        normal = sm.Max(0, sm.Piecewise((imp["k"] * sm.Max(pen, 0) ** sm.Float(imp["e"])
                                         + _sym_step(pen, 0, 0, imp["d_max"], imp["c_max"]) * rate, pen > 0),
                                        (0, True)))
        slip = d.contact_velocity[i, 0] + d.contact_rate[i] * radius
        speed = sm.Abs(slip)
        mu = sm.Piecewise((_sym_step(slip, -cou["v_s"], cou["mu_s"], cou["v_s"], -cou["mu_s"]), speed <= cou["v_s"]),
                          (-sm.sign(slip) * _sym_step(speed, cou["v_s"], cou["mu_s"], cou["v_d"], cou["mu_d"]),
                           speed < cou["v_d"]),
                          (-sm.sign(slip) * cou["mu_d"], True))
        tangential = mu * normal
        replace[inputs[f"{c}_fx"]] = tangential
        replace[inputs[f"{c}_fy"]] = normal
        replace[inputs[f"{c}_mz"]] = radius * tangential
    for i, q in enumerate(d.coordinates):
        if f"tau_{q.name}" in inputs:
            replace[inputs[f"tau_{q.name}"]] = -pj["stiffness"] * (q - rest[i]) - pj["damping"] * d.speeds[i]
    forcing = d.forcing.xreplace(replace)
    with tempfile.TemporaryDirectory() as tmp:
        pydy_rhs = generate_ode_function(forcing, d.coordinates, d.speeds, constants, mass_matrix=d.mass_matrix,
                                         coordinate_derivatives=sm.Matrix(d.speeds), generator="cython",
                                         constants_arg_type="array", tmp_dir=tmp)
    build_s = time.perf_counter() - t0
    p = np.array(request["params"])
    out = _race_lsoda(lambda t, x: pydy_rhs(x, t, p), request)
    out["derive_generate_compile_s"] = build_s
    return out


def _race_lsoda(rhs, request: dict) -> dict:
    """rhs(t, x) integrated by scipy's LSODA at each of the request's tolerances (atol = rtol), the
    median wall of its repeats; the trajectories go to the request's .npz file."""
    from scipy.integrate import solve_ivp

    t_out = np.array(request["t_out"])
    y0 = np.array(request["y0"])
    out = {"runs": []}
    trajectories = {}
    for rtol in request["tolerances"]:
        walls = []
        for _ in range(request["repeats"]):
            start = time.perf_counter()
            sol = solve_ivp(rhs, (t_out[0], t_out[-1]), y0, method="LSODA", t_eval=t_out, rtol=rtol, atol=rtol)
            walls.append(time.perf_counter() - start)
            if walls[-1] * request["repeats"] > request.get("max_wall_s", 120):
                break
        trajectories[f"{rtol:g}"] = sol.y.T if sol.status == 0 else np.full((len(t_out), len(y0)), np.nan)
        out["runs"].append({"rtol": rtol, "wall_s": float(np.median(walls)), "ok": sol.status == 0,
                            "rhs_evals": int(sol.nfev), "message": sol.message})
    np.savez(request["npz"], **trajectories)
    out["rhs_us"] = _median_call_us(lambda: rhs(0.0, y0), number=2000)
    return out


def main() -> int:
    request = json.load(sys.stdin)
    if request.get("mode") == "drop":
        print(json.dumps(drop_peer(request)))
        return 0
    if request.get("mode") == "drop-symbolic":
        print(json.dumps(drop_peer_symbolic(request)))
        return 0
    symbolic_solve_s = float(request.get("symbolic_solve_s", 0))
    from .build import compile_model
    from .derive import derive
    from .emit import emit
    from .spec import SPECS_DIR, load_spec

    out: dict = {}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        t0 = time.perf_counter()
        d = derive(load_spec(SPECS_DIR / "gait2d.toml"))
        t1 = time.perf_counter()
        emit(d, tmp / "generated", spec_rel="modelgen/specs/gait2d.toml")
        t2 = time.perf_counter()
        _, out["compile_s"] = compile_model(tmp / "generated" / "gait2d", tmp / "build")
        out["derive_s"], out["emit_s"] = t1 - t0, t2 - t1
        out["generate_s"] = t2 - t0
        # The mass-matrix solve, measured: each emitted variant timed from C at the same state.
        from .emit import SOLVERS

        for solve in SOLVERS:
            emit(d, tmp / solve, spec_rel="modelgen/specs/gait2d.toml", solve=solve)
            out[f"rhs_c_us_solve_{solve}"] = time_variant_c(tmp / solve / "gait2d", request)
        if symbolic_solve_s > 0:
            out["symbolic_solve"] = _symbolic_solve(d, symbolic_solve_s)

        try:
            import sympy as sm
            from pydy.codegen.ode_function_generators import generate_ode_function
        except ImportError as exc:
            out["pydy_error"] = f"PyDy is not installed ({exc}); install the [bench] extra"
            print(json.dumps(out))
            return 0
        constants = [sm.Symbol(p.name, real=True) for p in d.parameters]
        specifieds = [sm.Symbol(p.name, real=True) for p in d.inputs]
        t3 = time.perf_counter()
        rhs = generate_ode_function(d.forcing, d.coordinates, d.speeds, constants, mass_matrix=d.mass_matrix,
                                    coordinate_derivatives=sm.Matrix(d.speeds), specifieds=specifieds,
                                    generator="cython", constants_arg_type="array",
                                    specifieds_arg_type="array", tmp_dir=str(tmp / "pydy"))
        out["pydy_generate_compile_s"] = time.perf_counter() - t3
        x, r, p = (np.array(request[k], dtype=float) for k in ("x", "inputs", "params"))
        out["pydy_rhs_value"] = rhs(x, 0.0, r, p).tolist()
        out["pydy_rhs_us"] = _median_call_us(lambda: rhs(x, 0.0, r, p), number=5000)
        import pydy

        out["pydy_version"] = pydy.__version__
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
