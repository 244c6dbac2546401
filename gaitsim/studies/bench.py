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

from ..core.model import load_model

ROOT = Path(__file__).resolve().parents[2]  # the checkout: generated/ and modelgen/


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


# --- gaitsim bench drop: the race on the drop test ------------------------------------------------

RACE_TOLERANCES = (1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9)
RACE_BACKENDS = ("gaitsim", "gaitsim-rodas3", "cvode", "scipy-bdf", "scipy-lsoda")


def _median_wall(fn, repeats: int, budget_s: float = 60.0):
    walls, result = [], None
    for _ in range(repeats):
        result = fn()
        walls.append(result.wall_s)
        if sum(walls) > budget_s:
            break
    return float(np.median(walls)), result


def _race_error(system, y, ref_signals) -> float:
    from .drop import relative_error, signals

    sig = signals(system, y)
    return max(relative_error(sig[k], ref_signals[k]) for k in ref_signals)


def _ratio_at_equal_or_better_error(peer_runs, our_runs) -> list[float]:
    """For each peer run: its wall time over that of our fastest run with an error no larger."""
    ratios = []
    for p in peer_runs:
        if not np.isfinite(p["error"]):
            continue
        ours = [o["wall_s"] for o in our_runs if np.isfinite(o["error"]) and o["error"] <= p["error"]]
        if ours:
            ratios.append(p["wall_s"] / min(ours))
    return ratios


def drop_peer_request(system, y0, t, mode: str, tolerances, repeats: int, npz) -> dict:
    """What `python -m modelgen.bench` needs to integrate our drop as a PyDy peer (mode "drop" or
    "drop-symbolic"): every number of the system, so the peer integrates the same one."""
    return {"mode": mode, "params": system.params.tolist(), "impact": system.settings["impact"],
            "coulomb": system.settings["coulomb"], "passive_joints": system.settings["passive_joints"],
            "joint_rest": y0[: system.model.nq].tolist(), "y0": y0.tolist(), "t_out": t.tolist(),
            "tolerances": list(tolerances), "repeats": repeats, "npz": str(npz)}


def bench_drop(repeats: int = 5, with_pydy: bool = True, tolerances=RACE_TOLERANCES, progress=True) -> dict:
    import tempfile
    import tracemalloc

    from .drop import drop_system, output_times, reference_run, signals
    from ..core.simulate import simulate

    system, y0 = drop_system(normal="impact", friction="coulomb")
    t = output_times()
    ref = reference_run(system, y0, t)
    ref_signals = signals(system, ref.y)
    runs = []
    for backend in RACE_BACKENDS:
        for rtol in tolerances:
            if progress:
                print(f"  {backend} rtol {rtol:g}", file=sys.stderr, flush=True)
            wall, r = _median_wall(lambda b=backend, tol=rtol: simulate(system, y0, t, b, rtol=tol, atol=tol), repeats)
            runs.append({"backend": backend, "rtol": rtol, "wall_s": wall, "error": _race_error(system, r.y, ref_signals),
                         "ok": r.ok, "rhs_evals": r.stats.get("rhs_evals")})
    result = {"problem": "drop test, impact contact + Coulomb friction, 10 s at 1 kHz output",
              "reference": {"backend": "gaitsim", "rtol": ref.rtol, "wall_s": ref.wall_s}, "runs": runs}
    if with_pydy:
        # Two PyDy peers: contact forces in numpy around PyDy's right-hand side (how most users start),
        # and inside the symbolic equations, one generated function of the state (pygait2d's way).
        for mode, backend, label in (("drop", "pydy-lsoda", "contact forces in numpy"),
                                     ("drop-symbolic", "pydy-symbolic-lsoda", "contact forces in the symbolic equations")):
            if progress:
                print(f"  {backend} (PyDy's Cython right-hand side, {label}, + scipy LSODA; subprocess) ...",
                      file=sys.stderr, flush=True)
            with tempfile.TemporaryDirectory() as tmp:
                npz = Path(tmp) / "pydy.npz"
                request = drop_peer_request(system, y0, t, mode, tolerances, max(1, min(repeats, 3)), npz)
                proc = subprocess.run([sys.executable, "-m", "modelgen.bench"], input=json.dumps(request),
                                      capture_output=True, text=True, cwd=ROOT)
                if proc.returncode != 0:
                    raise RuntimeError(f"gaitsim bench drop: the PyDy peer ({label}) failed (it needs the [bench] "
                                       "extra):\n" + proc.stderr[-3000:])
                peer = json.loads(proc.stdout.strip().splitlines()[-1])
                data = np.load(npz)
                for run in peer["runs"]:
                    y = data[f"{run['rtol']:g}"]
                    runs.append({"backend": backend, "rtol": run["rtol"], "wall_s": run["wall_s"],
                                 "error": _race_error(system, y, ref_signals), "ok": run["ok"],
                                 "rhs_evals": run["rhs_evals"]})
                result[f"{backend.replace('-lsoda', '').replace('-', '_')}_rhs_us"] = peer["rhs_us"]
                if "derive_generate_compile_s" in peer:
                    result["pydy_symbolic_build_s"] = peer["derive_generate_compile_s"]
    ours = [r for r in runs if r["backend"] == "gaitsim"]
    for peer_name, key in (("pydy-lsoda", "ratio_vs_pydy_lsoda"), ("pydy-symbolic-lsoda", "ratio_vs_pydy_symbolic_lsoda"),
                           ("cvode", "ratio_vs_cvode"),
                           ("scipy-bdf", "ratio_vs_scipy_bdf"), ("scipy-lsoda", "ratio_vs_scipy_lsoda")):
        ratios = _ratio_at_equal_or_better_error([r for r in runs if r["backend"] == peer_name], ours)
        if ratios:
            result[key] = float(np.median(ratios))
            result[key + "_min"] = float(min(ratios))
    # Peak memory of a 10-s run with 1 kHz output, and with 11 outputs: it follows the outputs.
    memory = {}
    for n in (11, len(t)):
        tracemalloc.start()
        r = simulate(system, y0, np.linspace(0, t[-1], n), "gaitsim", rtol=1e-6, atol=1e-6)
        memory[f"outputs_{n}"] = {"peak_bytes": tracemalloc.get_traced_memory()[1], "steps": r.stats["steps"]}
        tracemalloc.stop()
    result["peak_memory"] = memory
    return result


def format_drop(r: dict) -> str:
    lines = [f"gaitsim bench drop: {r['problem']}; error = the seed's relative error (max over hip x, right ankle, "
             f"right heel force) against gaitsim at rtol {r['reference']['rtol']:g}", "",
             "| backend | rtol | wall (s) | error | rhs evaluations |", "|---|---|---|---|---|"]
    for run in r["runs"]:
        lines.append(f"| {run['backend']} | {run['rtol']:.0e} | {run['wall_s']:.4f} | {run['error']:.2e} | "
                     f"{run['rhs_evals']} |")
    lines.append("")
    for key, label in (("ratio_vs_pydy_lsoda", "PyDy + LSODA, contact forces in numpy"),
                       ("ratio_vs_pydy_symbolic_lsoda", "PyDy + LSODA, contact forces in the symbolic equations"),
                       ("ratio_vs_cvode", "CVODE (our kernels)"),
                       ("ratio_vs_scipy_bdf", "scipy BDF"), ("ratio_vs_scipy_lsoda", "scipy LSODA")):
        if key in r:
            lines.append(f"gaitsim is {r[key]:.1f}x faster than {label} at equal or better error "
                         f"(median over the peer's runs; least {r[key + '_min']:.1f}x)")
    for key, label in (("pydy_rhs_us", "contact forces in numpy"), ("pydy_symbolic_rhs_us", "forces in the equations")):
        if key in r:
            lines.append(f"PyDy right-hand side ({label}), one call from Python: {r[key]:.1f} us")
    if "pydy_symbolic_build_s" in r:
        lines.append(f"PyDy with the forces in the equations: derive + generate + compile {r['pydy_symbolic_build_s']:.1f} s")
    for k, m in r["peak_memory"].items():
        lines.append(f"peak Python memory, 10 s, {k.replace('_', ' ')}: {m['peak_bytes'] / 1024:.0f} KiB ({m['steps']} steps)")
    return "\n".join(lines)


def work_precision_figure(r: dict, path: Path) -> None:
    from ..plots import use_agg

    plt = use_agg()
    fig, ax = plt.subplots(figsize=(7, 5))
    for backend in dict.fromkeys(run["backend"] for run in r["runs"]):
        pts = [(run["wall_s"], run["error"]) for run in r["runs"] if run["backend"] == backend and np.isfinite(run["error"])]
        if pts:
            w, e = zip(*pts)
            ax.loglog(w, e, "o-", label=backend)
    ax.set(xlabel="wall time for 10 s simulated (s)", ylabel="relative error (seed's measure)",
           title="work-precision, drop test (impact + Coulomb)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# --- walking ----------------------------------------------------------------------------------

def _walk_worker_init():
    global _WALKER
    from ..walking.walker import Walker

    _WALKER = Walker()


def _walk_once(speed_offset: float) -> tuple[bool, int]:
    y0 = _WALKER.initial_state()
    y0[_WALKER.model.nq] += speed_offset  # a spread of starting speeds, as a search would try
    r = _WALKER.simulate(steps=10, y0=y0)
    return r.fell, r.steps


WALK_OURS_RTOLS = (3e-4, 2e-4, 1e-4, 7e-5, 5e-5, 3e-5, 2e-5, 1e-5, 5e-6, 2e-6, 1e-6, 1e-7)
WALK_PEER_RTOLS = (1e-3, 3e-4, 1e-4, 5e-5, 3e-5, 2e-5, 1e-5, 5e-6, 3e-6, 1e-6, 1e-7, 1e-8)  # as dense as ours where the levels fall
WALK_REFERENCE_RTOL = 1e-9
WALK_ERROR_LEVELS_MM = (3.0, 1.0, 0.3, 0.1, 0.03, 0.01)  # hip path errors at which the race compares costs


def _walk_signals(walker, Y) -> dict:
    """The race's measures along states Y: the hip's path (m) and the summed ground reaction (N)."""
    out = walker.system.contact_outputs(Y[:, :walker.system.ny])
    return {"hip": Y[:, :2], "grf": np.column_stack([out["fx"].sum(axis=1), out["fy"].sum(axis=1)])}


def _walk_errors(walker, Y, ref: dict) -> tuple[float, float]:
    """(hip path error, mm: the largest distance from the reference's hip; ground reactions' RMS
    error, % body weight, the worse of horizontal and vertical)."""
    if Y.shape[0] != ref["hip"].shape[0] or not np.all(np.isfinite(Y)):
        return float("inf"), float("inf")
    sig = _walk_signals(walker, Y)
    hip = 1e3 * float(np.max(np.hypot(*(sig["hip"] - ref["hip"]).T)))
    weight = walker.model.body_mass(walker.params) * 9.81
    grf = 100.0 * float(np.max(np.sqrt(np.mean((sig["grf"] - ref["grf"]) ** 2, axis=0)))) / weight
    return hip, grf


def _walk_peer(walker, y0, t_out, backend: str, rtol: float, jacobian: bool = True) -> tuple[np.ndarray, float, dict]:
    """One peer run on the walk's own C right-hand side (controller included) without event
    restarts: (states at t_out, NaN where it failed; wall s; counts). jacobian: the peer is given
    our analytic Jacobian (Walk.jacobian, as the issue asks: the same Jacobian we have), else it
    takes its own by differences."""
    import time

    rhs, jac = walker.kernel.rhs, walker.kernel.jacobian
    Y = np.full((len(t_out), walker.kernel.ny), np.nan)
    if backend == "lsoda":
        from scipy.integrate import solve_ivp

        start = time.perf_counter()
        sol = solve_ivp(rhs, (float(t_out[0]), float(t_out[-1])), y0, method="LSODA",
                        rtol=rtol, atol=rtol / 10, t_eval=t_out, jac=jac if jacobian else None)
        wall = time.perf_counter() - start
        Y[:sol.y.shape[1]] = sol.y.T
        return Y, wall, {"rhs_evals": int(sol.nfev), "jacobians": int(sol.njev), "ok": sol.status == 0}
    try:
        from sksundae.cvode import CVODE
    except ImportError as exc:  # a ValueError, so the command line says it in one line
        raise ValueError("gaitsim bench walk: the CVODE peer needs scikit-sundae (the [test] extra: make setup; "
                         "or pip install scikit-sundae)") from exc

    def f(t, y, yp):
        yp[:] = rhs(t, y)

    def jacfn(t, y, yp, JJ):
        JJ[:, :] = jac(t, y)

    solver = CVODE(f, method="BDF", rtol=rtol, atol=rtol / 10, max_num_steps=10_000_000,
                   jacfn=jacfn if jacobian else None)
    start = time.perf_counter()
    sol = solver.solve(t_out, y0)
    wall = time.perf_counter() - start
    n = min(len(sol.t), len(t_out))
    Y[:n] = np.asarray(sol.y)[:n]
    return Y, wall, {"ok": bool(sol.success) and n == len(t_out), "steps": int(getattr(sol, "nsteps", -1) or -1)}


def walk_time_split(walker, result, simulate_s: float) -> dict:
    """Where a walk (`result`, whose simulate() took simulate_s) spends its time, from the
    integrator's counts and the C timings of one right-hand side and one Jacobian at mid-walk: the
    right-hand sides' and the Jacobians' shares of simulate(), how many right-hand sides were
    finite-difference Jacobian columns (none with the analytic Jacobian), the factorizations and
    rejected steps."""
    st = result.stats
    mid = result.states[len(result.states) // 2]
    rhs_s = walker.kernel.time_rhs(mid, repeats=20000)
    analytic = walker.settings["integration"]["jacobian"] == "analytic"
    # A Jacobian by differences is ny right-hand sides (counted in rhs_evals); an analytic one is one call.
    jac_s = walker.kernel.time_jacobian(mid, repeats=2000) if analytic else walker.kernel.ny * rhs_s
    jac_rhs = 0 if analytic else st["jacobians"] * walker.kernel.ny
    return {"simulate_s": simulate_s, "integrate_s": float(result.wall_s), "rhs_us": 1e6 * rhs_s,
            "jacobian": walker.settings["integration"]["jacobian"], "jacobian_us": 1e6 * jac_s,
            "rhs_evals": st["rhs_evals"], "rhs_evals_jacobian": jac_rhs, "steps": st["steps"], "rejected": st["rejected"],
            "jacobians": st["jacobians"], "factorizations": st["factorizations"],
            "rhs_share_of_simulate": (st["rhs_evals"] - jac_rhs) * rhs_s / simulate_s,
            "jacobian_share_of_simulate": st["jacobians"] * jac_s / simulate_s,
            "jacobian_share_of_rhs": jac_rhs / max(st["rhs_evals"], 1)}


def bench_walk(repeats: int = 5, walks: int = 1000, with_peers: bool = True, progress: bool = True) -> dict:
    """The default walk: its median wall time, its error against a tight reference, 1000 walks on
    all cores; and a work-precision race on the walk's own C right-hand side over the same
    simulated time, ours at several tolerances against scipy's LSODA and SUNDIALS' CVODE (BDF,
    scikit-sundae) at theirs, every error against our integrator at rtol 1e-9 (checked against
    CVODE at 1e-10 in the same run)."""
    import time
    from multiprocessing import Pool

    from ..walking.walker import Walker, load_walk_settings

    def say(msg):
        if progress:
            print(f"  {msg}", file=sys.stderr, flush=True)

    walker = Walker()
    ig = walker.settings["integration"]
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        result = walker.simulate(steps=10)
        times.append(time.perf_counter() - t0)
    cores = os.cpu_count() or 1
    say(f"{walks} walks on {cores} cores")
    offsets = np.linspace(-0.05, 0.05, walks)
    t0 = time.perf_counter()
    with Pool(cores, initializer=_walk_worker_init) as pool:
        outcomes = pool.map(_walk_once, offsets, chunksize=max(1, walks // (4 * cores)))
    thousand = time.perf_counter() - t0
    out = {"walk_s_median": float(np.median(times)), "walk_s_min": float(np.min(times)),
           "thousand_s": thousand * 1000.0 / walks, "walks": walks, "walks_wall_s": thousand, "cores": cores,
           "walks_fell": int(sum(f for f, _ in outcomes)), "simulated_s": float(result.time_s[-1]),
           "steps": result.steps, "integrator_steps": result.stats["steps"], "rhs_evals": result.stats["rhs_evals"],
           "default_rtol": ig["rtol"], "default_jacobian_max_age": ig["jacobian_max_age"],
           "machine": f"{platform.machine()}, {cores} cores", "seed_dynaflexpro_thousand_s": 8 * 3600.0}
    # The default walk itself against the same walk at the reference tolerance, row by row.
    say(f"the default walk at rtol {WALK_REFERENCE_RTOL:g} (the reference)")
    tight = Walker(load_walk_settings(overrides={"integration": {
        "rtol": WALK_REFERENCE_RTOL, "atol": WALK_REFERENCE_RTOL / 10, "jacobian_max_age": 1, "max_wall_s": 600.0}}))
    ref_walk = tight.simulate(duration_s=float(result.time_s[-1]))
    n = min(len(ref_walk.time_s), len(result.time_s))
    ref_sig = _walk_signals(walker, ref_walk.states[:n])
    out["walk_error_mm"], out["walk_grf_error_pct_bw"] = _walk_errors(walker, result.states[:n], ref_sig)
    out["reference_tolerance"] = f"rtol {WALK_REFERENCE_RTOL:g}, atol {WALK_REFERENCE_RTOL / 10:g}, a fresh Jacobian every step"
    out["time_split"] = walk_time_split(walker, result, out["walk_s_median"])
    # The same default walk with the Jacobian by differences (the engine before the analytic one),
    # timed in this run: the before of the time split.
    fd = Walker(load_walk_settings(overrides={"integration": {"jacobian": "differences"}}))
    fd_times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fd_result = fd.simulate(steps=10)
        fd_times.append(time.perf_counter() - t0)
    out["walk_s_median_differences"] = float(np.median(fd_times))
    out["time_split_differences"] = walk_time_split(fd, fd_result, out["walk_s_median_differences"])
    if not with_peers:
        return out
    # The race: one integration over the walk's simulated time, no phase stops, same start.
    y0 = walker.initial_state()
    t_out = np.arange(0.0, float(result.time_s[-1]) + 1e-9, 0.005)

    def ours(rtol, age):
        Y, stats, _ = walker.kernel.integrate(0.0, y0, t_out, rtol=rtol, atol=rtol / 10, h_max=ig["h_max"],
                                              jacobian_max_age=age, max_wall_s=600.0)
        return Y, stats

    t0 = time.perf_counter()
    ref_Y, _ = ours(WALK_REFERENCE_RTOL, 1)
    out["reference_wall_s"] = time.perf_counter() - t0
    ref = _walk_signals(walker, ref_Y)
    runs = []
    say("reference check: CVODE at rtol 1e-10")
    check_Y, _, _ = _walk_peer(walker, y0, t_out, "cvode", 1e-10)
    out["reference_vs_cvode_1e-10_mm"], out["reference_vs_cvode_1e-10_grf_pct_bw"] = _walk_errors(walker, check_Y, ref)
    # Every point runs `repeats` times, the points taken in turn (round-robin): a slow spell of a
    # shared machine then falls on ours and the peers' alike, and each point keeps its median.
    points = [("gaitsim", r) for r in WALK_OURS_RTOLS] + [(b, r) for b in ("lsoda", "cvode") for r in WALK_PEER_RTOLS]
    walls, last = {p: [] for p in points}, {}
    for rep in range(repeats):
        say(f"the race, round {rep + 1} of {repeats}: ours at {len(WALK_OURS_RTOLS)} tolerances, "
            f"LSODA and CVODE at {len(WALK_PEER_RTOLS)} each")
        for backend, rtol in points:
            if backend == "gaitsim":
                t0 = time.perf_counter()
                Y, stats = ours(rtol, ig["jacobian_max_age"])
                walls[backend, rtol].append(time.perf_counter() - t0)
                stats = {"rhs_evals": stats["rhs_evals"], "steps": stats["steps"], "ok": stats["status"] == 0}
            else:
                Y, wall, stats = _walk_peer(walker, y0, t_out, backend, rtol)
                walls[backend, rtol].append(wall)
            last[backend, rtol] = (Y, stats)
    for backend, rtol in points:
        Y, stats = last[backend, rtol]
        hip, grf = _walk_errors(walker, Y, ref)
        runs.append({"backend": backend, "rtol": rtol, "wall_s": float(np.median(walls[backend, rtol])),
                     "hip_error_mm": hip, "grf_error_pct_bw": grf, **stats})
    out["runs"] = runs

    def cost_at(backend, level):  # the least wall time of a run at least this accurate
        walls = [r["wall_s"] for r in runs if r["backend"] == backend and r["hip_error_mm"] <= level]
        return min(walls) if walls else None

    for backend, key in (("lsoda", "ratio_vs_lsoda_walk"), ("cvode", "ratio_vs_cvode_walk")):
        levels = []
        for level in WALK_ERROR_LEVELS_MM:
            mine, theirs = cost_at("gaitsim", level), cost_at(backend, level)
            levels.append({"error_mm": level, "gaitsim_s": mine, "peer_s": theirs,
                           "ratio": theirs / mine if mine and theirs else None})
        out[key + "_levels"] = levels
        ratios = [lv["ratio"] for lv in levels if lv["ratio"] is not None]
        out[key] = float(min(ratios)) if ratios else None
    out["peers"] = ("scipy LSODA and CVODE (BDF, scikit-sundae 'cvode'), each on the walk's C right-hand side "
                    "and given our analytic Jacobian (Walk.jacobian), both through Python, atol = rtol / 10, "
                    "no event restarts (ours restarts at every contact event)")
    return out


def format_walk(r: dict) -> str:
    sp = r["time_split"]
    lines = [f"one ten-step walk ({r['simulated_s']:.2f} s simulated, {r['steps']} steps) at the default "
             f"(rtol {r['default_rtol']:g}, Jacobian kept {r['default_jacobian_max_age']} steps): median "
             f"{1e3 * r['walk_s_median']:.1f} ms (least {1e3 * r['walk_s_min']:.1f} ms, "
             f"{r['simulated_s'] / r['walk_s_median']:.0f}x real time), {r['integrator_steps']} integrator steps, "
             f"{r['rhs_evals']} right-hand sides",
             f"  against the same walk at the reference ({r['reference_tolerance']}): hip path within "
             f"{r['walk_error_mm']:.3f} mm, ground reactions within {r['walk_grf_error_pct_bw']:.2f} % BW RMS",
             f"  time split: {sp['rhs_evals']} right-hand sides {100 * sp['rhs_share_of_simulate']:.0f} % of simulate() "
             f"({sp['rhs_us']:.2f} us each), {sp['jacobians']} analytic Jacobians "
             f"{100 * sp['jacobian_share_of_simulate']:.0f} % ({sp['jacobian_us']:.2f} us each), "
             f"{sp['factorizations']} factorizations, {sp['rejected']} rejected steps",
             f"  the same walk with the Jacobian by differences (before): median "
             f"{1e3 * r['walk_s_median_differences']:.1f} ms ({r['walk_s_median_differences'] / r['walk_s_median']:.2f}x "
             f"the analytic one's), {r['time_split_differences']['rhs_evals']} right-hand sides "
             f"({100 * r['time_split_differences']['jacobian_share_of_rhs']:.0f} % of them Jacobian columns)",
             f"{r['walks']} walks on {r['cores']} cores: {r['walks_wall_s']:.1f} s "
             f"(per 1000: {r['thousand_s']:.1f} s; {r['walks_fell']} fell); the seed: about 8 hours with DynaFlexPro"]
    if "runs" in r:
        lines += ["", f"work-precision over {r['simulated_s']:.2f} s of the walk; error against gaitsim at rtol "
                  f"{WALK_REFERENCE_RTOL:g}, which CVODE at 1e-10 meets within {r['reference_vs_cvode_1e-10_mm']:.4f} mm "
                  f"and {r['reference_vs_cvode_1e-10_grf_pct_bw']:.3f} % BW", "",
                  "| backend | rtol | wall (ms) | hip path error (mm) | GRF error (% BW RMS) |", "|---|---|---|---|---|"]
        for run in r["runs"]:
            lines.append(f"| {run['backend']} | {run['rtol']:.0e} | {1e3 * run['wall_s']:.1f} | "
                         f"{run['hip_error_mm']:.4f} | {run['grf_error_pct_bw']:.3f} |")
        lines.append("")
        for key, label in (("ratio_vs_lsoda_walk", "LSODA"), ("ratio_vs_cvode_walk", "CVODE")):
            lv = ", ".join(f"{x['error_mm']:g} mm " + (f"{x['ratio']:.1f}x" if x["ratio"] else "-") for x in r[key + "_levels"])
            least = f"{r[key]:.1f}x" if r[key] is not None else "none"
            lines.append(f"against {label}, its cost over ours for a hip path error at most: {lv}; least {least}")
        lines.append(f"peers: {r['peers']}")
    return "\n".join(lines)


def walk_work_precision_figure(r: dict, path: Path) -> None:
    from ..plots import use_agg

    from matplotlib.ticker import NullFormatter

    plt = use_agg()
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.5))
    for backend in dict.fromkeys(run["backend"] for run in r["runs"]):
        pts = [(run["wall_s"], run["hip_error_mm"], run["grf_error_pct_bw"]) for run in r["runs"]
               if run["backend"] == backend and np.isfinite(run["hip_error_mm"]) and run["hip_error_mm"] > 0]
        if pts:
            w, e, g = zip(*pts)
            axes[0].loglog(w, e, "o-", label=backend)
            axes[1].loglog(w, g, "o-", label=backend)
    default = [run for run in r["runs"] if run["backend"] == "gaitsim" and run["rtol"] == r["default_rtol"]]
    for run in default:
        axes[0].plot(run["wall_s"], run["hip_error_mm"], "k*", ms=12, zorder=5, label="gaitsim, the default")
        axes[1].plot(run["wall_s"], run["grf_error_pct_bw"], "k*", ms=12, zorder=5, label="gaitsim, the default")
    axes[0].axhspan(min(WALK_ERROR_LEVELS_MM), max(WALK_ERROR_LEVELS_MM), color="0.9", zorder=0)
    axes[0].set(xlabel=f"wall time for {r['simulated_s']:.1f} s of walking (s)", ylabel="hip path error (mm)",
                title="work-precision, the default walk")
    axes[1].set(xlabel=f"wall time for {r['simulated_s']:.1f} s of walking (s)", ylabel="ground reaction error (% BW RMS)",
                title="the same runs: ground reactions")
    for ax in axes:
        ax.grid(True, which="both", alpha=0.3)
        ax.xaxis.set_minor_formatter(NullFormatter())  # the minor labels of a short log axis overlap
        ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# --- foot recovery: the errors-in-variables fit on synthetic stances whose truth is known --------

def bench_foot_recovery(paths=("csu1", "csu2", "winter"), seeds=(0, 1), with_prescribed: bool = True,
                        hide_chain: bool = False, progress=None) -> dict:
    """Null cases (truth in the base class: foot_rigid2, volumetric, Coulomb; gaitsim.foot.synth)
    on real ankle paths, each seed a lab drawn from the foot-fit issue's ranges; the
    errors-in-variables fit against the truth, beside the truth's own physics driven by the
    recorded path (the problem) and, with_prescribed, the prescribed-kinematics fit on the same
    stance (the peer of the same run). hide_chain drops the lab's chain from the headers, as an
    unseen lab's file would come: the fit then compares unfiltered model markers (a white prior).
    Every recording here is synthetic."""
    import time

    from ..foot import eiv, synth
    from ..foot.fit import DrivenFoot, stance_errors

    say = progress or (lambda message: None)
    cases = []
    prescribed = DrivenFoot("foot_rigid2", "volumetric") if with_prescribed else None
    for name in paths:
        say(f"truth on the real path {name} ...")
        truth = synth.truth_for(name)
        for seed in seeds:
            rec, tr = synth.null_case(name, seed)
            if hide_chain:
                from ..foot.chain import LAB_HEADERS

                for key in LAB_HEADERS:
                    rec.meta.pop(key, None)
            ph_true = tr["physics"]
            model = eiv.StanceModel(eiv.StanceData.from_recording(rec), eiv.EIVOptions())
            fx, fy, _, _, _ = model.predict(ph_true, model.start(tr["offsets_N"]))
            w = model.d.weight_n
            t0 = time.perf_counter()
            res = eiv.fit_stances([rec])
            wall = time.perf_counter() - t0
            row, ph = res.stances[0], res.physics
            centre = [1e3 * float(np.hypot(a[0] - b[0], a[1] - b[1])) for a, b in ((ph.heel, ph_true.heel), (ph.meta, ph_true.meta))]
            case = {"path": name, "source": truth.path.source, "seed": seed, "lab": {k: (round(v, 3) if isinstance(v, float) else v)
                                                                                   for k, v in tr["lab"]["chain"].items()},
                    "marker_noise_mm": 1e3 * tr["lab"]["marker_sigma_m"],
                    "normal_noise_pct_bw": tr["normal_noise_rms_pct_bw"], "friction_noise_pct_bw": tr["friction_noise_rms_pct_bw"],
                    "true_physics_prescribed_normal_pct_bw": 100 * float(np.sqrt(np.mean((fy - rec.grf_y_N) ** 2))) / w,
                    "true_physics_prescribed_friction_pct_bw": 100 * float(np.sqrt(np.mean((fx - rec.grf_x_N) ** 2))) / w,
                    "normal_rmse_over_noise": row["normal_rmse_pct_bw"] / tr["normal_noise_rms_pct_bw"],
                    "friction_rmse_over_noise": row["friction_rmse_pct_bw"] / tr["friction_noise_rms_pct_bw"],
                    "cop_rmse_cm": row["cop_rmse_cm"], "centre_error_mm": max(centre), "heel_centre_error_mm": centre[0],
                    "meta_centre_error_mm": centre[1], "mu_error": ph.mu - ph_true.mu, "mu_identified": res.mu_identified,
                    "mu_lower_bound": res.mu_lower_bound, "true_mu": ph_true.mu,
                    "heel_pad_error_mm": row["peak_heel_compression_mm"] - tr["peak_heel_compression_mm"],
                    "meta_pad_error_mm": row["peak_meta_compression_mm"] - tr["peak_meta_compression_mm"],
                    "k_heel_error_pct": 100 * (ph.k_heel / ph_true.k_heel - 1), "k_meta_error_pct": 100 * (ph.k_meta / ph_true.k_meta - 1),
                    "correction_rms_mm": row["correction_rms_mm"], "params_at_bounds": res.at_bounds, "wall_s": wall}
            if prescribed is not None:
                t0 = time.perf_counter()
                old = prescribed.fit([rec])
                e = stance_errors(rec, old.traces[0])
                case["prescribed_fit"] = {
                    "normal_rmse_over_noise": 100 * float(np.sqrt(np.mean(e[0] ** 2))) / tr["normal_noise_rms_pct_bw"],
                    "friction_rmse_over_noise": 100 * float(np.sqrt(np.mean(e[1] ** 2))) / tr["friction_noise_rms_pct_bw"],
                    "mu_error": old.parameters.mu - ph_true.mu,
                    "heel_pad_error_mm": old.peak_compression_mm["heel"] - tr["peak_heel_compression_mm"],
                    "meta_pad_error_mm": old.peak_compression_mm["metatarsal"] - tr["peak_meta_compression_mm"],
                    "wall_s": time.perf_counter() - t0}
            say(f"  {name} seed {seed}: normal {case['normal_rmse_over_noise']:.2f}x noise, friction "
                f"{case['friction_rmse_over_noise']:.2f}x, centres {centre[0]:.1f} / {centre[1]:.1f} mm, pads "
                f"{case['heel_pad_error_mm']:+.2f} / {case['meta_pad_error_mm']:+.2f} mm, {wall:.1f} s")
            cases.append(case)

    def worst(key, rows=cases):
        return max(abs(c[key]) for c in rows) if rows else float("nan")

    identified = [c for c in cases if c["mu_identified"]]
    return {"cases": cases, "synthetic": True, "chain_in_headers": not hide_chain,
            "normal_rmse_over_noise": worst("normal_rmse_over_noise"),
            "friction_rmse_over_noise": worst("friction_rmse_over_noise"),
            "centre_error_mm": worst("centre_error_mm"),
            "mu_error": worst("mu_error", identified), "mu_identified_cases": len(identified),
            "pad_error_mm": max(worst("heel_pad_error_mm"), worst("meta_pad_error_mm")),
            "wall_s_per_case": float(np.median([c["wall_s"] for c in cases])),
            "targets": {"normal_rmse_over_noise": 1.5, "centre_error_mm": 5.0, "mu_error": 0.05, "pad_error_mm": 1.0}}


def format_foot_recovery(r: dict) -> str:
    lines = ["SYNTHETIC null cases: truth foot_rigid2 (volumetric, Coulomb) on real ankle paths, a lab per seed"
             + ("" if r.get("chain_in_headers", True) else "; the lab's chain hidden from the fit (white prior)"),
             "| path | seed | marker filter (Hz) | true physics, recorded path: normal / friction (% BW) | fit normal / "
             "friction (x noise) | centres (mm) | pads (mm) | mu (true) | correction (mm) | s | prescribed fit: normal / "
             "friction (x noise), pads (mm) |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    for c in r["cases"]:
        mu = f"{c['true_mu'] + c['mu_error']:.2f} ({c['true_mu']:.2f})" + ("" if c["mu_identified"] else
                                                                             f", not identified: >= {c['mu_lower_bound']:.2f}")
        old = c.get("prescribed_fit")
        peer = (f"{old['normal_rmse_over_noise']:.1f} / {old['friction_rmse_over_noise']:.1f}, "
                f"{old['heel_pad_error_mm']:+.1f} / {old['meta_pad_error_mm']:+.1f}") if old else "-"
        lines.append(f"| {c['path']} | {c['seed']} | {c['lab']['marker_cutoff_hz']:.1f} | "
                     f"{c['true_physics_prescribed_normal_pct_bw']:.1f} / {c['true_physics_prescribed_friction_pct_bw']:.1f} | "
                     f"{c['normal_rmse_over_noise']:.2f} / {c['friction_rmse_over_noise']:.2f} | "
                     f"{c['heel_centre_error_mm']:.1f} / {c['meta_centre_error_mm']:.1f} | "
                     f"{c['heel_pad_error_mm']:+.2f} / {c['meta_pad_error_mm']:+.2f} | {mu} | {c['correction_rms_mm']:.2f} | "
                     f"{c['wall_s']:.1f} | {peer} |")
    t = r["targets"]
    lines.append(f"worst: normal {r['normal_rmse_over_noise']:.2f}x noise (target {t['normal_rmse_over_noise']}), "
                 f"friction {r['friction_rmse_over_noise']:.2f}x, centres {r['centre_error_mm']:.1f} mm (target "
                 f"{t['centre_error_mm']:g}), pads {r['pad_error_mm']:.2f} mm (target {t['pad_error_mm']:g}), mu "
                 + (f"{r['mu_error']:.3f}" if r["mu_identified_cases"] else "not identified in any case")
                 + f" over {r['mu_identified_cases']} case(s) that slide (target {t['mu_error']:g}); "
                 f"{r['wall_s_per_case']:.1f} s per case (median)")
    return "\n".join(lines)


DIAGNOSE_TARGETS = {"accuracy": 0.9, "false_alarm_rate": 0.1, "wall_s_per_case": 60.0}


def _diagnose_case(job: tuple) -> dict:
    """One blind case: a SYNTHETIC stance with a concealed effect, diagnosed from the recording alone."""
    import time

    from ..foot import synth
    from ..diagnose import diagnose

    effect, path, seed = job
    try:
        rec, key = synth.effect_case(effect, path, seed)
    except synth.Undetectable as e:  # no case to diagnose: reported apart, never scored
        return {"effect": effect, "path": path, "seed": seed, "undetectable": str(e)}
    t0 = time.perf_counter()
    d = diagnose([rec])
    wall = time.perf_counter() - t0
    named = d.added[0] if d.added else ("undetermined" if d.undetermined else "none")
    right = [c for c in d.candidates if c.name == effect and c.accepted]
    return {"effect": effect, "path": path, "seed": seed, "named": named, "added": d.added,
            "undetermined": d.undetermined, "wall_s": wall, "effect_size": key["size"],
            "effect_on_truth": key["effect_on_truth"], "residual_variance": d.residual_variance,
            "base_errors": d.base_errors, "final_errors": d.final_errors,
            "validation_improved": (bool(right[0].validation_after["cop_rmse_cm"] < right[0].validation_before["cop_rmse_cm"])
                                    if right else None),
            "candidates": [{"name": c.name, "round": c.round, "statistic": c.statistic, "threshold": c.threshold,
                            "validation_gain": c.validation_gain, "accepted": c.accepted} for c in d.candidates],
            "noise_pct_bw": key["normal_noise_rms_pct_bw"], "left_after_refit": key.get("left_after_refit"),
            "absorbed_pct": key.get("absorbed_pct")}


def bench_diagnose(effects=None, paths=("csu1", "csu2", "winter"), seeds=(1, 2), jobs: int = 2, progress=None) -> dict:
    """Blind diagnoses of SYNTHETIC stances (gaitsim.foot.synth.effect_case): every effect and the null
    case on each real ankle path and seed, on `jobs` processes (one BLAS thread each), and the
    confusion matrix of what was named first against what was concealed."""
    import concurrent.futures as cf
    import multiprocessing as mp

    from ..diagnose import CATALOG
    from ..foot import synth

    effects = tuple(effects or synth.EFFECTS)
    work = [(e, p, s) for e in effects for p in paths for s in seeds]
    say = progress or (lambda m: None)
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[var] = "1"  # the children start with one BLAS thread each
    cases = []
    with cf.ProcessPoolExecutor(max_workers=max(1, jobs), mp_context=mp.get_context("spawn")) as pool:
        futures = {pool.submit(_diagnose_case, job): job for job in work}
        for fut in cf.as_completed(futures):
            c = fut.result()
            cases.append(c)
            done = f"[{len(cases)}/{len(work)}] {c['effect']} on {c['path']} seed {c['seed']}: "
            say(done + (f"named {c['named']} ({c['wall_s']:.0f} s)" if "named" in c else "no detectable size (not scored)"))
    cases.sort(key=lambda c: (effects.index(c["effect"]), c["path"], c["seed"]))
    undetectable = [c for c in cases if "undetectable" in c]
    cases = [c for c in cases if "undetectable" not in c]
    labels = [e.name for e in CATALOG] + ["none", "undetermined"]
    confusion = {e: {lab: sum(1 for c in cases if c["effect"] == e and c["named"] == lab) for lab in labels} for e in effects}
    effect_cases = [c for c in cases if c["effect"] != "none"]
    null_cases = [c for c in cases if c["effect"] == "none"]
    right = [c for c in effect_cases if c["named"] == c["effect"]]
    wrong = [c for c in cases if c["named"] not in ("none", "undetermined", c["effect"])]
    return {"synthetic": True, "accuracy": len(right) / len(effect_cases) if effect_cases else float("nan"),
            "false_alarm_rate": (sum(1 for c in null_cases if c["added"]) / len(null_cases)) if null_cases else float("nan"),
            "wrong_claim_rate": len(wrong) / len(cases) if cases else float("nan"),
            "undetermined_rate": sum(1 for c in cases if c["undetermined"]) / len(cases) if cases else float("nan"),
            "improved_when_right": sum(1 for c in right if c["validation_improved"]) / len(right) if right else float("nan"),
            "confusion": confusion, "labels": labels, "cases": cases,
            "wall_s_per_case": float(np.median([c["wall_s"] for c in cases])) if cases else float("nan"),
            "wall_s_max": max((c["wall_s"] for c in cases), default=float("nan")), "targets": DIAGNOSE_TARGETS,
            "paths": list(paths), "seeds": list(seeds), "effects": list(effects), "undetectable": undetectable,
            "detectable_after_refit": synth.DETECTABLE_AFTER_REFIT}


def format_diagnose(r: dict) -> str:
    labels = r["labels"]
    lines = ["SYNTHETIC concealed-effect stances (gaitsim synth), diagnosed blind from each recording alone",
             "| concealed \\ named first | " + " | ".join(labels) + " |", "|---|" + "---|" * len(labels)]
    for e, row in r["confusion"].items():
        lines.append(f"| {e} | " + " | ".join(str(row[lab]) for lab in labels) + " |")
    lines += ["", "| effect | path | seed | size | on the truth: normal (% BW) / COP (mm) | left after the base's refit: "
              "normal (% BW) / COP (mm) | base fit: normal (% BW) / COP (cm), variance | named | s |",
              "|---|---|---|---|---|---|---|---|---|"]
    for c in r["cases"]:
        size = ", ".join(f"{k} {v:.3g}" if isinstance(v, float) else f"{k} {v}" for k, v in c["effect_size"].items()) or "-"
        b, left = c["base_errors"], c.get("left_after_refit") or {}
        lines.append(f"| {c['effect']} | {c['path']} | {c['seed']} | {size} | {c['effect_on_truth']['normal_rms_pct_bw']:.1f} / "
                     f"{c['effect_on_truth']['cop_rms_mm']:.1f} | {left.get('normal_rms_pct_bw', float('nan')):.2f} / "
                     f"{left.get('cop_rms_mm', float('nan')):.1f} | {b['normal_rmse_pct_bw']:.2f} / {b['cop_rmse_cm']:.2f}, "
                     f"{c['residual_variance']:.2f} | {c['named']} | {c['wall_s']:.0f} |")
    for c in r.get("undetectable", []):
        lines.append(f"not scored: {c['undetectable']}")
    t = r["targets"]
    lines.append(f"accuracy {r['accuracy']:.2f} (target >= {t['accuracy']}), false alarms {r['false_alarm_rate']:.2f} "
                 f"(target <= {t['false_alarm_rate']}), wrong claims {r['wrong_claim_rate']:.2f}, undetermined "
                 f"{r['undetermined_rate']:.2f}, validation improved when right {r['improved_when_right']:.2f}; "
                 f"{r['wall_s_per_case']:.0f} s per case (median; max {r['wall_s_max']:.0f}; target {t['wall_s_per_case']:g})")
    return "\n".join(lines)
