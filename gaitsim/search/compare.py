"""The seed's comparison, reproduced (`gaitsim compare-search`): its original pattern search and its
greedy variant from the same start and with the same budget, and CMA-ES beside them.

The seed reported (Fourier coefficients of the joint trajectories, ~720 simulations each): the
original search improved once in 717 simulations; the greedy one found a gait of 47.6 % less cost,
26.1 % less than the original's best; 543 of 721 simulations fell. The reductions here depend on
the start (ours is the committed default walk), so they are reported beside the seed's, not
matched to them.
"""
from __future__ import annotations

import math
from pathlib import Path

SEED_PAPER = {"greedy_cost_reduction_pct": 47.6, "greedy_vs_original_pct": 26.1, "original_improvements": 1,
              "original_evaluations": 717, "fell": 543, "evaluations": 721}
METHODS = ("pattern", "greedy", "cma")


def compare(problem, budget: int = 700, out="out/compare_search", seed: int = 1, executor_kind: str = "processes",
            processes: int | None = None, scheduler: str | None = None, resume: bool = False,
            progress: bool = True) -> dict:
    from .executors import make
    from .report import winter_cost
    from .run import _json_safe, optimize, write_result

    out = Path(out)
    results = {}
    executor = make(executor_kind, processes, scheduler)
    try:
        for method in METHODS:
            r = optimize(problem, method, budget, out / method, executor, seed=seed,
                         resume=resume and (out / method / "search.json").is_file(), progress=progress,
                         write_outputs=False)
            s = write_result(problem, r)
            s["result"] = r
            results[method] = s
    finally:
        executor.close()
    rows = []
    for method, s in results.items():
        gait = s.get("best_gait", {})
        rows.append({"name": method, "cost_reduction_pct": s["cost_reduction_pct"],
                     "evaluations_to_best": s["evaluations_to_best"], "evaluations": s["evaluations"],
                     "fall_fraction": s["fall_fraction"], "fail_fraction": s["fail_fraction"],
                     "best_cost_J_kg_m": s["best_cost_J_kg_m"], "speed_m_s": gait.get("speed_m_s", math.nan),
                     "peak_grf_y_bw": gait.get("peak_grf_y_bw", math.nan),
                     "stance_fraction": gait.get("stance_fraction", math.nan),
                     "loading_rate_bw_s": gait.get("loading_rate_bw_s", math.nan),
                     "peak_loading_rate_bw_s": gait.get("peak_loading_rate_bw_s", math.nan),
                     "angle_rms_deg": gait.get("angle_rms_deg", {}).get("all", math.nan),
                     "clean": gait.get("clean"), "wall_s": s["wall_s"]})
    by = {r["name"]: r for r in rows}
    greedy_vs = (100.0 * (1 - by["greedy"]["best_cost_J_kg_m"] / by["pattern"]["best_cost_J_kg_m"])
                 if all(math.isfinite(by[m]["best_cost_J_kg_m"]) for m in ("greedy", "pattern")) else math.nan)
    try:
        winter = winter_cost(problem.cost)["cost_J_kg_m"]
    except (OSError, ValueError):  # without the recordings: reported as unknown
        winter = math.nan
    report = {"winter_cost_J_kg_m": winter, "start_cost_J_kg_m": results["pattern"]["start_cost_J_kg_m"],
              "budget": budget, "seed": seed, "cost_model": problem.cost,
              "speed_band_m_s": list(problem.speed_band_m_s), "methods": rows, "greedy_vs_original_pct": greedy_vs,
              "seed_paper": SEED_PAPER}
    figure({m: s["result"] for m, s in results.items()}, out / "compare.png", winter)
    from ..core.outputs import write_file_atomically
    import json

    report = _json_safe(report)
    write_file_atomically(out / "compare.json", json.dumps(report, indent=1))
    return report


def figure(results: dict, path: Path, winter: float) -> Path:
    import numpy as np

    from ..plots import save, use_agg

    plt = use_agg()
    fig, ax = plt.subplots(figsize=(8, 4.2))
    colours = {"pattern": "tab:gray", "greedy": "tab:blue", "cma": "tab:green"}
    names = {"pattern": "original pattern search", "greedy": "greedy pattern search", "cma": "CMA-ES"}
    for method, r in results.items():
        obj = np.array([e["objective"] if e["feasible"] else np.inf for e in r.evaluations])
        ax.step(np.arange(1, len(obj) + 1), np.minimum.accumulate(obj), where="post", color=colours[method],
                label=f"{names[method]} ({sum(e['fell'] for e in r.evaluations)} fell, "
                      f"{sum(not e['feasible'] for e in r.evaluations)} failed)")
    if math.isfinite(winter):
        ax.axhline(winter, color="k", ls="--", lw=1, label=f"Winter's recorded gait ({winter:.2f})")
    ax.set(xlabel="evaluation", ylabel="best feasible objective (J/(kg m)):\ncost of transport + realism term",
           title="The seed's comparison: the same start, the same budget")
    ax.legend(fontsize=8)
    save(fig, path)
    return path


def format_table(report: dict) -> str:
    def f(v, fmt):
        return "-" if v is None or (isinstance(v, float) and not math.isfinite(v)) else format(v, fmt)

    head = (f"{'method':<10}{'cost J/(kg m)':>14}{'reduction %':>13}{'evals to best':>14}{'failed %':>10}"
            f"{'fell %':>8}{'speed m/s':>11}{'peak BW':>9}{'load max BW/s':>15}{'stance':>8}{'angles RMS deg':>16}")
    lines = [head]
    for r in report["methods"]:
        lines.append(f"{r['name']:<10}{f(r['best_cost_J_kg_m'], '.3f'):>14}{f(r['cost_reduction_pct'], '.1f'):>13}"
                     f"{r['evaluations_to_best']:>14}{f(100 * (r['fail_fraction'] or 0), '.1f'):>10}"
                     f"{f(100 * (r['fall_fraction'] or 0), '.1f'):>8}{f(r['speed_m_s'], '.3f'):>11}"
                     f"{f(r['peak_grf_y_bw'], '.2f'):>9}{f(r['peak_loading_rate_bw_s'], '.0f'):>15}{f(r['stance_fraction'], '.3f'):>8}{f(r['angle_rms_deg'], '.1f'):>16}")
    sp = report["seed_paper"]
    lines.append(f"start {f(report['start_cost_J_kg_m'], '.3f')} J/(kg m); Winter's recorded gait under the same cost model "
                 f"{f(report['winter_cost_J_kg_m'], '.3f')} J/(kg m); greedy's best {f(report['greedy_vs_original_pct'], '.1f')} % "
                 f"below the original's (the seed: greedy {sp['greedy_cost_reduction_pct']} % less than its start, "
                 f"{sp['greedy_vs_original_pct']} % below the original's)")
    return "\n".join(lines)
