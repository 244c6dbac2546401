"""`gaitsim convergence`: the seed's Table 1 for every backend and contact law, with a figure."""
from __future__ import annotations

import json
import sys
from pathlib import Path

from .drop import (DURATION_S, REFERENCE_RTOL, SEED_TABLE_1, SIGNALS, TOLERANCES, drop_system, output_times,
                   reference_run, relative_error, signals)
from ..core.simulate import simulate

DEFAULT_BACKENDS = ("gaitsim", "cvode", "scipy-bdf", "scipy-lsoda")


def run_convergence(contacts=("impact", "volumetric"), backends=DEFAULT_BACKENDS, tolerances=TOLERANCES,
                    duration=DURATION_S, max_wall_s=600.0, progress=True) -> dict:
    t = output_times(duration)
    rows, references = [], {}
    for contact in contacts:
        system, y0 = drop_system(normal=contact)
        if progress:
            print(f"[{contact}] reference: gaitsim at rtol = atol = {REFERENCE_RTOL:g} ...", file=sys.stderr, flush=True)
        ref = reference_run(system, y0, t)
        ref_signals = signals(system, ref.y)
        # An independent check of the reference: CVODE at the same tolerance.
        check = simulate(system, y0, t, "cvode", rtol=REFERENCE_RTOL, atol=REFERENCE_RTOL, max_wall_s=max_wall_s)
        check_err = {k: relative_error(v, ref_signals[k]) for k, v in signals(system, check.y).items()} if check.ok else None
        references[contact] = {"wall_s": ref.wall_s, "stats": ref.stats, "events": len(ref.events),
                               "cvode_check_error": check_err, "signals": ref_signals}
        for backend in backends:
            for rtol in tolerances:
                if progress:
                    print(f"[{contact}] {backend} rtol {rtol:g} ...", file=sys.stderr, flush=True)
                r = simulate(system, y0, t, backend, rtol=rtol, atol=rtol, max_wall_s=max_wall_s)
                sig = signals(system, r.y)
                rows.append({"backend": backend, "contact": contact, "rtol": rtol, "wall_s": r.wall_s,
                             "ok": r.ok, "message": r.message,
                             "err_hip_x": relative_error(sig["hip_x"], ref_signals["hip_x"]),
                             "err_ankle_angle": relative_error(sig["ankle_r"], ref_signals["ankle_r"]),
                             "err_heel_force": relative_error(sig["heel_r_force"], ref_signals["heel_r_force"]),
                             "rhs_evals": r.stats.get("rhs_evals")})
    return {"duration_s": duration, "reference_rtol": REFERENCE_RTOL, "rows": rows, "references": references,
            "t": t}


def markdown(result: dict) -> str:
    lines = [f"Drop test, {result['duration_s']:g} s simulated, relative error against gaitsim at rtol = atol = "
             f"{result['reference_rtol']:g} (seed's measure: max |difference| / max |reference|).", "",
             "| contact | backend | rtol | wall (s) | err hip x | err right ankle | err right heel force | status |",
             "|---|---|---|---|---|---|---|---|"]
    for r in result["rows"]:
        lines.append(f"| {r['contact']} | {r['backend']} | {r['rtol']:.0e} | {r['wall_s']:.3f} | {r['err_hip_x']:.2e} | "
                     f"{r['err_ankle_angle']:.2e} | {r['err_heel_force']:.2e} | {'ok' if r['ok'] else r['message'][:40]} |")
    lines += ["", "Seed (Table 1, wall s for 10 s): DynaFlexPro + ode15s 4.1 / 7.3 / 30 at 1e-5 / 1e-7 / 1e-9; "
              "Adams 29 (did not converge at 1e-5) / 33 / 36."]
    for contact, ref in result["references"].items():
        chk = ref["cvode_check_error"]
        chk_txt = ", ".join(f"{k} {v:.1e}" for k, v in chk.items()) if chk else "CVODE failed"
        lines.append(f"Reference ({contact}): {ref['wall_s']:.2f} s, {ref['stats']['steps']} steps, {ref['events']} "
                     f"contact events; CVODE at the same tolerance differs by {chk_txt}.")
    return "\n".join(lines)


def figure(result: dict, path: Path) -> None:
    from ..plots import use_agg

    plt = use_agg()
    t = result["t"]
    contacts = list(result["references"])
    fig, axes = plt.subplots(3, len(contacts), figsize=(6 * len(contacts), 8), sharex=True, squeeze=False)
    labels = {"hip_x": "hip x (m)", "ankle_r": "right ankle angle (rad)", "heel_r_force": "right heel normal force (N)"}
    for j, contact in enumerate(contacts):
        sig = result["references"][contact]["signals"]
        for i, name in enumerate(SIGNALS):
            ax = axes[i, j]
            ax.plot(t, sig[name], "k", lw=1)
            ax.set_ylabel(labels[name])
            if i == 0:
                ax.set_title(f"drop test, {contact} contact (reference run)")
        axes[-1, j].set_xlabel("time (s)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main_convergence(args) -> int:
    from ..core.outputs import check_target, output_folder
    from ..core.reports import plain

    target = check_target(args.out)
    result = run_convergence(contacts=args.contact, backends=args.backends, duration=args.duration,
                             progress=not args.json)
    public = {k: v for k, v in result.items() if k not in ("t", "references")}
    public["references"] = {c: {k: v for k, v in r.items() if k != "signals"} for c, r in result["references"].items()}
    public["seed_table_1"] = {k: {f"{t:g}": v for t, v in d.items()} for k, d in SEED_TABLE_1.items()}
    with output_folder(target, job="gaitsim convergence") as out:
        figure(result, out / "drop_signals.png")
        (out / "convergence.json").write_text(json.dumps(plain(public), indent=2))
    if args.json:
        print(json.dumps(plain(public), indent=2))
    else:
        print(markdown(result))
        print(f"\nwrote {target / 'convergence.json'}, {target / 'drop_signals.png'} and {target / 'run.json'}")
    return 0
