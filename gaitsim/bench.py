"""Benchmarks: figures printed with the peer measured in the same run (never asserted in tests)."""
from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
import timeit
from pathlib import Path

import numpy as np

from .model import load_model

ROOT = Path(__file__).resolve().parent.parent


def _bench_state(model):
    """A fixed, gait-like but generic state and load (seeded), the same for every backend."""
    rng = np.random.default_rng(2026)
    x = np.concatenate([rng.uniform(-0.5, 0.5, model.nq), rng.normal(0.0, 1.0, model.nq)])
    x[model.index("state", "hip_y")] = 0.95
    return x, rng.normal(0.0, 20.0, len(model.input_names))


def bench_kernels(repeats: int = 7, with_generation: bool = True, symbolic_solve_s: float = 0.0) -> dict:
    model = load_model("gait2d")
    params = np.asarray(model.default_parameters())
    x, inputs = _bench_state(model)
    c_us = float(np.median([model.kernel.time_rhs(x, inputs, params, 200_000) for _ in range(repeats)]) * 1e6)
    number = 20_000
    py_us = float(np.median(timeit.repeat(lambda: model.rhs(0.0, x, inputs, params), number=number,
                                          repeat=repeats)) / number * 1e6)
    result = {"machine": f"{platform.machine()} {os.cpu_count()} cores, Python {platform.python_version()}",
              "rhs_c_us": c_us, "rhs_python_us": py_us}
    if not with_generation:
        return result
    request = json.dumps({"x": x.tolist(), "inputs": inputs.tolist(), "params": params.tolist(),
                          "symbolic_solve_s": symbolic_solve_s})
    proc = subprocess.run([sys.executable, "-m", "modelgen.bench"], input=request, capture_output=True,
                          text=True, cwd=ROOT)
    if proc.returncode != 0:
        raise RuntimeError("gaitsim bench kernels: the generation benchmark (python -m modelgen.bench) failed; "
                           "it needs the [generate] and [bench] extras (make setup):\n" + proc.stderr[-3000:])
    gen = json.loads(proc.stdout.strip().splitlines()[-1])
    ours = model.rhs(0.0, x, inputs, params)
    result.update({k: v for k, v in gen.items() if k != "pydy_rhs_value"})
    if "pydy_rhs_value" in gen:
        theirs = np.array(gen["pydy_rhs_value"])
        result["pydy_max_rel_difference"] = float(np.max(np.abs(theirs - ours)) / np.max(np.abs(ours)))
        # Like for like: both right-hand sides called from Python with the same arrays.
        result["ratio_vs_pydy"] = gen["pydy_rhs_us"] / py_us
        result["ratio_c_vs_pydy"] = gen["pydy_rhs_us"] / c_us
        ours_total = gen["generate_s"] + gen["compile_s"]
        pydy_total = gen["derive_s"] + gen["pydy_generate_compile_s"]
        result["generate_compile_s"] = ours_total
        result["pydy_derive_generate_compile_s"] = pydy_total
        result["ratio_build_vs_pydy"] = pydy_total / ours_total
    return result


def format_kernels(r: dict) -> str:
    rows = [("right-hand side, called from C (our C loop)", f"{r['rhs_c_us']:.3f} µs"),
            ("right-hand side, called from Python (gaitsim)", f"{r['rhs_python_us']:.3f} µs")]
    if "pydy_rhs_us" in r:
        rows += [("right-hand side, PyDy Cython generator, from Python", f"{r['pydy_rhs_us']:.3f} µs"),
                 ("  ratio PyDy / gaitsim (both from Python)", f"{r['ratio_vs_pydy']:.1f}x"),
                 ("  ratio PyDy / gaitsim C", f"{r['ratio_c_vs_pydy']:.1f}x"),
                 ("  agreement (max relative difference)", f"{r['pydy_max_rel_difference']:.1e}")]
    if "generate_s" in r:
        rows += [("derive (sympy.physics.mechanics, Kane)", f"{r['derive_s']:.2f} s"),
                 ("emit (CSE, C, header, module, manifest)", f"{r['emit_s']:.2f} s"),
                 ("compile (C compiler, -O3)", f"{r['compile_s']:.2f} s"),
                 ("derive + emit + compile, gaitsim", f"{r['generate_compile_s']:.2f} s")]
    for key in sorted(k for k in r if k.startswith("rhs_c_us_solve_")):
        rows.append((f"right-hand side from C, mass-matrix solve '{key[len('rhs_c_us_solve_'):]}'",
                     f"{r[key]:.3f} µs"))
    if "symbolic_solve" in r:
        s = r["symbolic_solve"]
        rows.append(("symbolic solve M^-1 f (sympy LUsolve)", f"{s['seconds']:.0f} s, {s['ops']} ops" if s["finished"]
                     else f"not finished in {s['limit_s']:.0f} s"))
    if "pydy_generate_compile_s" in r:
        rows += [("derive + generate + compile, PyDy", f"{r['pydy_derive_generate_compile_s']:.2f} s"),
                 ("  ratio PyDy / gaitsim", f"{r['ratio_build_vs_pydy']:.1f}x")]
    if "pydy_error" in r:
        rows.append(("PyDy", r["pydy_error"]))
    width = max(len(a) for a, _ in rows)
    lines = [f"gaitsim bench kernels ({r['machine']})", "", f"| {'what':<{width}} | value |",
             f"|{'-' * (width + 2)}|-------|"]
    lines += [f"| {a:<{width}} | {b} |" for a, b in rows]
    return "\n".join(lines)
