"""Generation-side figures for `gaitsim bench kernels` (run as a subprocess: it needs sympy).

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


def main() -> int:
    request = json.load(sys.stdin)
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
