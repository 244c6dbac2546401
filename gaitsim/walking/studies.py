"""Walking studies: how far the default walk carries, counted strictly (steps.py).

`gaitsim study subjects|speeds|pushes|perturb` each runs a set of ten-step walks (cases) in
parallel, prints a table (or `--json`: `cases`, each with its inputs, `clean`, `fell`, `scuffs`,
`speed_m_s` and the other faults, and `clean_fraction`), and writes the cases and a figure into
--out:

- subjects: a grid of body masses x heights, each at its Froude-similar preferred speed (subject.py);
- speeds: target speeds, with the achieved mean speed (a case tracks when within 0.05 m/s);
- pushes: half-sine pushes on the trunk of several impulses, forward and backward, at several
  phases of a stride (after the fourth step), with the recovery of speed and pitch drawn;
- perturb: every Fourier coefficient of the joint trajectories scaled by 1 + U(-f, f), a fixed seed;
- footslap: the feet's volumetric contact made softer and more damped (issue 9's question of what
  softens the heel strike's foot slap), the controller left as tuned for the default feet;
- starts: walks from quiet standing, for the subjects' grid at their preferred speeds and for the
  default subject at the speeds' targets, with how each started (job.start_summary: the backward
  shift of the centre of pressure, the first heel strike, the step at which the target speed is
  reached).
"""
from __future__ import annotations

import copy
import math
import sys
from dataclasses import dataclass
from multiprocessing import Pool

import numpy as np

from .steps import FAULTS

SPEED_TOLERANCE_M_S = 0.05  # issue 9: tracked when the mean speed is within this of the target
# The speed a walk settles at: its last four steps' (a ten-step mean still holds the start's transient:
# at 0.8 m/s the mean is 0.84 and the last steps 0.92, measured)
STEADY_STEPS = 4
PUSH_AFTER_STEP = 4         # pushes land in the stride that begins at this step's heel strike


@dataclass(frozen=True)
class Case:
    """One walk of a study: its inputs, each optional (None: the default)."""
    body_mass_kg: float | None = None
    height_m: float | None = None
    target_speed_m_s: float | None = None
    push_impulse_Ns: float | None = None
    push_onset_s: float | None = None
    push_phase: float | None = None          # where in the stride the push begins (0: heel strike), for tables
    perturbation_seed: int | None = None
    perturbation_fraction: float | None = None
    contact_damping_s_m: float | None = None     # volumetric a (contact.toml's is 0.5 s/m)
    contact_stiffness_scale: float | None = None  # times contact.toml's k_v
    from_standing: bool | None = None            # start from quiet standing (Walker.simulate)
    stop: bool | None = None                     # come back to quiet standing after the last step

    def inputs(self) -> dict:
        return {k: v for k, v in self.__dict__.items() if v is not None}


def perturbed(traj, seed: int, fraction: float):
    """The trajectories with every Fourier coefficient (C0, A_k, B_k of each joint) times 1 + U(-f, f)."""
    rng = np.random.default_rng(seed)
    out = copy.deepcopy(traj)
    for joint in sorted(out.series):
        fs = out.series[joint]
        fs.c0 *= 1 + fraction * rng.uniform(-1, 1)
        fs.a = fs.a * (1 + fraction * rng.uniform(-1, 1, len(fs.a)))
        fs.b = fs.b * (1 + fraction * rng.uniform(-1, 1, len(fs.b)))
    return out


def walker_for(case: Case, settings=None, trajectories=None, start_trajectories=None):
    from ..core.model import load_model
    from .trajectories import load_trajectories
    from .walker import Walker

    traj = trajectories  # None: the committed gait, with its fast companion for walks above its speed
    if case.perturbation_seed is not None:
        traj = perturbed(traj or load_trajectories(), case.perturbation_seed, case.perturbation_fraction)
    params = None
    if case.body_mass_kg is not None or case.height_m is not None:
        params = load_model("gait2d").default_parameters(case.body_mass_kg, case.height_m)
    contact = None
    if case.contact_damping_s_m is not None or case.contact_stiffness_scale is not None:
        from ..core.contact import load_settings
        from .walker import load_walk_settings

        contact = load_settings()
        scale = 1.0 if case.contact_stiffness_scale is None else case.contact_stiffness_scale
        contact["volumetric"]["k_v"] *= scale
        if case.contact_damping_s_m is not None:
            contact["volumetric"]["a"] = case.contact_damping_s_m
        # The same load on a softer sphere: volumetric force ~ k_v d^2, so the start sinks by 1/sqrt(scale).
        settings = copy.deepcopy(settings) if settings is not None else load_walk_settings()
        settings["initial"]["penetration"] /= math.sqrt(scale)
    return Walker(settings, traj, params, contact_settings=contact, speed_m_s=case.target_speed_m_s,
                  start_trajectories=start_trajectories)


def run_case(case: Case, settings=None, trajectories=None, steps: int = 10, keep_series: bool = False,
             start_trajectories=None) -> dict:
    """Walk one case; the row of the study (and, with keep_series, time, speed and pitch). A walk from
    standing starts on start_trajectories when given (a gait of one's own has no start gait else)."""
    from .walker import Push

    walker = walker_for(case, settings, trajectories, start_trajectories)
    push = None
    if case.push_impulse_Ns is not None:
        push = Push(case.push_impulse_Ns, case.push_onset_s)
    r = walker.simulate(steps=steps, push=push, from_standing=bool(case.from_standing), stop=bool(case.stop))
    case_inputs = {**case.inputs(), "target_speed_m_s": walker.settings["velocity"]["speed_target"]}
    faults = r.gait.faults()
    from .job import start_summary, stride_means, stride_table

    strides = stride_table(walker, r)
    step_speeds = [s["speed_m_s"] for s in strides]
    steady = float(np.mean(step_speeds[-STEADY_STEPS:])) if len(step_speeds) >= STEADY_STEPS else float("nan")
    row = {**case_inputs, "clean": bool(r.clean),
           "fell": bool(r.fell), "steps": r.steps, **faults, "speed_m_s": r.speed_m_s(), "steady_speed_m_s": steady,
           **stride_means(strides),
           "not_clean_because": r.not_clean_because(), "fall_reason": r.fall_reason}
    if case.from_standing:
        st = start_summary(walker, r, strides)
        row.update({k: st[k] for k in ("cop_shift_back_mm", "first_heel_strike_s", "steps_to_target")})
    if case.stop:
        sp = r.stop or {"at_rest": False, "at_rest_s": None, "distance_m": float("nan"), "feet_apart_m": float("nan"),
                        "peak_grf_y_bw": float("nan")}
        row.update({"at_rest": bool(sp["at_rest"]), "at_rest_s": sp["at_rest_s"], "stop_distance_m": sp["distance_m"],
                    "feet_apart_m": sp["feet_apart_m"], "stop_peak_grf_y_bw": sp["peak_grf_y_bw"]})
    if keep_series:
        names = list(r.state_names)
        row["series"] = {"time_s": r.time_s, "speed_m_s": r.states[:, names.index("hip_x_rate")],
                         "pitch_deg": -np.degrees(r.states[:, names.index("trunk_pitch")])}
    return row


def _run(args):
    case, settings, trajectories, steps, start_trajectories = args
    try:
        return run_case(case, settings, trajectories, steps, start_trajectories=start_trajectories)
    except (ValueError, ArithmeticError) as e:  # a case the walker refuses is a row, not the end of the study
        from .job import STRIDE_MEANS

        return {**case.inputs(), "clean": False, "fell": True, "steps": 0, **dict.fromkeys(FAULTS, 0),
                "speed_m_s": float("nan"), "steady_speed_m_s": float("nan"), **dict.fromkeys(STRIDE_MEANS, float("nan")),
                "not_clean_because": [f"error: {e}"], "fall_reason": str(e), "target_speed_m_s": case.target_speed_m_s}


def run_cases(cases, settings=None, trajectories=None, steps: int = 10, processes: int | None = None,
              label: str = "walks", start_trajectories=None) -> list[dict]:
    """The rows of all cases, in order, walked on `processes` processes (default: all cores), with a
    progress bar on stderr."""
    from tqdm import tqdm

    jobs = [(c, settings, trajectories, steps, start_trajectories) for c in cases]
    processes = processes or None
    rows = []
    with Pool(processes) as pool, tqdm(total=len(jobs), desc=label, unit="walk", file=sys.stderr,
                                       disable=None, leave=False) as bar:
        for row in pool.imap(_run, jobs, chunksize=max(1, len(jobs) // 64)):
            rows.append(row)
            bar.update()
    return rows


def subject_cases(masses=(50.0, 65.0, 80.0, 95.0, 110.0), heights=(1.5, 1.625, 1.75, 1.875, 2.0)) -> list[Case]:
    return [Case(body_mass_kg=float(m), height_m=float(h)) for m in masses for h in heights]


def speed_cases(speeds=(0.8, 0.9, 1.0, 1.1, 1.2, 1.3, 1.4, 1.5, 1.6)) -> list[Case]:
    return [Case(target_speed_m_s=float(v)) for v in speeds]


def perturb_cases(draws: int = 200, fraction: float = 0.10, seed: int = 0) -> list[Case]:
    seeds = np.random.SeedSequence(seed).generate_state(draws)
    return [Case(perturbation_seed=int(s), perturbation_fraction=float(fraction)) for s in seeds]


def push_cases(settings=None, trajectories=None, impulses=(-40.0, -30.0, -20.0, -15.0, -10.0, -5.0, 5.0, 10.0, 15.0,
                                                           20.0, 30.0, 40.0), phases: int = 8) -> list[Case]:
    """Pushes starting at `phases` evenly spaced points of the stride that begins at the
    PUSH_AFTER_STEP-th step of the unpushed walk (so each lands at a known phase of the gait)."""
    from .walker import Walker

    base = Walker(settings, trajectories).simulate(steps=PUSH_AFTER_STEP + 2)
    strikes = [t for t, _ in base.heel_strikes]
    if len(strikes) < PUSH_AFTER_STEP + 2:
        raise RuntimeError(f"the unpushed walk made {len(strikes)} steps, fewer than the "
                           f"{PUSH_AFTER_STEP + 2} that place the pushes: {base.fall_reason}")
    t0, t1 = strikes[PUSH_AFTER_STEP - 1], strikes[PUSH_AFTER_STEP + 1]
    return [Case(push_impulse_Ns=float(j), push_onset_s=float(t0 + k / phases * (t1 - t0)), push_phase=k / phases)
            for j in impulses for k in range(phases)]


def footslap_cases(dampings=(0.5, 1.0, 2.0, 4.0), stiffness_scales=(1.0, 0.5, 0.25)) -> list[Case]:
    return [Case(contact_damping_s_m=float(a), contact_stiffness_scale=float(k)) for k in stiffness_scales
            for a in dampings]


def _grid_and_speeds(**how) -> list[Case]:
    """Every subject of the grid at the preferred speed, and the default subject at each target
    speed of the speeds study, each walked `how` (Case fields)."""
    return ([Case(body_mass_kg=c.body_mass_kg, height_m=c.height_m, **how) for c in subject_cases()]
            + [Case(target_speed_m_s=c.target_speed_m_s, **how) for c in speed_cases()])


def start_cases() -> list[Case]:
    """From standing: the subjects' grid and the speeds (_grid_and_speeds)."""
    return _grid_and_speeds(from_standing=True)


STOP_AFTER_STEPS = 6  # the stops study: six steps, then the stop (the stopping gait was searched on 5 and 7 too)


def stop_cases() -> list[Case]:
    """Stops after STOP_AFTER_STEPS steps from a heel strike: the subjects' grid and the speeds."""
    return _grid_and_speeds(stop=True)


def summary(study: str, rows: list[dict]) -> dict:
    clean = [r["clean"] for r in rows]
    out = {"study": study, "cases": rows, "clean_fraction": float(np.mean(clean)) if rows else float("nan"),
           "clean": int(sum(clean)), "fell": int(sum(r["fell"] for r in rows)), "total": len(rows)}
    if study == "starts":
        within = [r.get("steps_to_target") is not None and r["steps_to_target"] <= 3 and r["clean"] for r in rows]
        out["target_within_3_steps_fraction"] = float(np.mean(within)) if rows else float("nan")
    if study == "stops":
        out["at_rest_fraction"] = float(np.mean([bool(r.get("at_rest")) and r["clean"] for r in rows])) if rows else float("nan")
    if study == "speeds":
        for r in rows:
            r["speed_error_m_s"] = r["speed_m_s"] - r["target_speed_m_s"]
            r["tracked"] = bool(r["clean"] and abs(r["speed_error_m_s"]) <= SPEED_TOLERANCE_M_S)
            r["steady_tracked"] = bool(r["clean"] and abs(r["steady_speed_m_s"] - r["target_speed_m_s"])
                                       <= SPEED_TOLERANCE_M_S)
        out["tracked_fraction"] = float(np.mean([r["tracked"] for r in rows]))
        out["steady_tracked_fraction"] = float(np.mean([r["steady_tracked"] for r in rows]))
    return out


def format_table(result: dict) -> str:
    rows = result["cases"]
    keys = []  # every column any row has, in the order they first appear (a study may mix case kinds)
    for r in rows:
        keys += [k for k in r if k not in keys and k not in ("not_clean_because", "fall_reason", "series")]
    width = {k: max(len(k), 6) for k in keys}

    def cell(v, k):
        if v is None:
            text = "-"
        elif isinstance(v, bool):
            text = "yes" if v else "no"
        elif isinstance(v, float):
            text = f"{v:.3f}" if math.isfinite(v) else "-"
        else:
            text = str(v)
        return f"{text:>{width[k]}}"

    lines = ["  ".join(f"{k:>{width[k]}}" for k in keys) + "  why not clean"]
    lines += ["  ".join(cell(r.get(k), k) for k in keys) + "  " + "; ".join(r["not_clean_because"]) for r in rows]
    tail = f"{result['study']}: {result['clean']} of {result['total']} clean ({100 * result['clean_fraction']:.0f} %), " \
           f"{result['fell']} fell"
    if "target_within_3_steps_fraction" in result:
        tail += f"; clean and at the target speed within 3 steps in {100 * result['target_within_3_steps_fraction']:.0f} %"
    if "tracked_fraction" in result:
        tail += f"; speed within {SPEED_TOLERANCE_M_S} m/s of the target and clean in " \
                f"{100 * result['tracked_fraction']:.0f} %"
    if "at_rest_fraction" in result:
        tail += f"; clean and at rest on both feet after the stop in {100 * result['at_rest_fraction']:.0f} %"
    return "\n".join(lines + [tail])


def _subject_grid(ax, rows, note, title, speed_first=False) -> None:
    """Rows of a body mass x height grid as cells: green clean, yellow faults, red fell, each with
    its faults and note(row) written in (the note first when speed_first)."""
    masses = sorted({r["body_mass_kg"] for r in rows})
    heights = sorted({r["height_m"] for r in rows})
    grid = np.zeros((len(heights), len(masses)))
    for r in rows:
        grid[heights.index(r["height_m"]), masses.index(r["body_mass_kg"])] = 1.0 if r["clean"] else (
            0.0 if r["fell"] else 0.5)
    ax.imshow(grid, origin="lower", cmap="RdYlGn", vmin=0, vmax=1, aspect="auto")
    for r in rows:
        i, j = heights.index(r["height_m"]), masses.index(r["body_mass_kg"])
        state = "clean" if r["clean"] else ", ".join(r["not_clean_because"])
        ax.text(j, i, f"{note(r)}\n{state}" if speed_first else f"{state}\n{note(r)}",
                ha="center", va="center", fontsize=7, color="black" if grid[i, j] == 0.5 else "white")
    ax.set_xticks(range(len(masses)), [f"{m:g}" for m in masses])
    ax.set_yticks(range(len(heights)), [f"{h:g}" for h in heights])
    ax.set(xlabel="body mass (kg)", ylabel="height (m)", title=title)


def figure(result: dict, path, extra=None) -> None:
    from ..plots import save, use_agg

    plt = use_agg()
    rows, study = result["cases"], result["study"]
    if study == "starts":
        fig, axes = plt.subplots(1, 2, figsize=(13, 5), gridspec_kw={"width_ratios": [1.3, 1]})

        def reached(r):
            n = r.get("steps_to_target")
            return f"target at step {n}" if n is not None else "target not reached"

        _subject_grid(axes[0], [r for r in rows if r.get("body_mass_kg") is not None], reached,
                      "Subjects from standing, preferred speed\n(green clean, yellow faults, red fell; step at "
                      "which the target speed is reached)")
        speed_rows = [r for r in rows if r.get("body_mass_kg") is None]
        for r in speed_rows:
            n = r.get("steps_to_target")
            axes[1].plot(r["target_speed_m_s"], n if n is not None else 11, "o" if r["clean"] else "x",
                         color="tab:green" if r["clean"] else ("tab:red" if r["fell"] else "tab:orange"))
        axes[1].axhline(3, color="0.5", ls="--", lw=1)
        axes[1].set(xlabel="target speed (m/s)", ylabel="step reaching the target speed (11: never)",
                    ylim=(0, 11.5), title="Default subject from standing (dashed: issue 9's three steps)")
    elif study == "stops":
        fig, axes = plt.subplots(1, 2, figsize=(13, 5), gridspec_kw={"width_ratios": [1.3, 1]})

        def rested(r):
            return f"at rest after {r['at_rest_s']:.2f} s" if r.get("at_rest") else ""

        # a cell is green only at rest: a clean walk still moving after its stop is yellow
        cells = [{**r, "clean": r["clean"] and bool(r.get("at_rest")),
                  "not_clean_because": r["not_clean_because"] or ([] if r.get("at_rest") else ["still moving"])}
                 for r in rows if r.get("body_mass_kg") is not None]
        _subject_grid(axes[0], cells, rested,
                      f"Subjects stopping after {STOP_AFTER_STEPS} steps at the preferred speed\n(green at rest, "
                      "yellow still moving or faults, red fell; time from the last heel strike to rest)")
        for r in [r for r in rows if r.get("body_mass_kg") is None]:
            rest = r.get("at_rest_s") if r.get("at_rest") else None
            axes[1].plot(r["target_speed_m_s"], rest if rest is not None else 3.2, "o" if rest is not None else "x",
                         color="tab:green" if rest is not None else ("tab:red" if r["fell"] else "tab:orange"))
        axes[1].set(xlabel="target speed (m/s)", ylabel="last heel strike to rest (s; 3.2: not at rest)",
                    ylim=(0, 3.4), title="Default subject stopping (o at rest, x not)")
    elif study == "subjects":
        fig, ax = plt.subplots(figsize=(7, 5))
        _subject_grid(ax, rows, lambda r: f"{r['speed_m_s']:.2f} m/s",
                      f"Ten-step walks at the preferred speed: {result['clean']} of {result['total']} clean\n"
                      "(green clean, yellow faults, red fell; mean speed in each)", speed_first=True)
    elif study == "speeds":
        fig, ax = plt.subplots(figsize=(6, 5))
        tgt = np.array([r["target_speed_m_s"] for r in rows])
        got = np.array([r[k] for r in rows for k in ("speed_m_s", "steady_speed_m_s")])
        lo, hi = min(tgt.min(), np.nanmin(got, initial=tgt.min())) - 0.1, max(tgt.max(), np.nanmax(got, initial=0)) + 0.1
        ax.fill_between([lo, hi], [lo - SPEED_TOLERANCE_M_S, hi - SPEED_TOLERANCE_M_S],
                        [lo + SPEED_TOLERANCE_M_S, hi + SPEED_TOLERANCE_M_S], color="0.9", label="within 0.05 m/s")
        for r in rows:
            ax.plot(r["target_speed_m_s"], r["speed_m_s"], "o" if r["clean"] else "x",
                    color="tab:green" if r["clean"] else ("tab:red" if r["fell"] else "tab:orange"))
            ax.plot(r["target_speed_m_s"], r["steady_speed_m_s"], "^", mfc="none", color="tab:blue")
        ax.plot([], [], "^", mfc="none", color="tab:blue", label=f"last {STEADY_STEPS} steps")
        ax.plot([], [], "o", color="tab:green", label="clean")
        ax.plot([], [], "x", color="tab:orange", label="faults")
        ax.plot([], [], "x", color="tab:red", label="fell")
        ax.set(xlabel="target speed (m/s)", ylabel="speed (m/s): the walk's mean, its last steps", xlim=(lo, hi), ylim=(lo, hi),
               title=f"Speed tracking over ten steps: {sum(r['tracked'] for r in rows)} of {len(rows)} by the mean,\n"
                     f"{sum(r['steady_tracked'] for r in rows)} by the last {STEADY_STEPS} steps")
        ax.legend(fontsize=8)
    elif study == "pushes":
        impulses = sorted({r["push_impulse_Ns"] for r in rows})
        phases = sorted({r["push_phase"] for r in rows})
        fig, axes = plt.subplots(1, 2, figsize=(13, 5), gridspec_kw={"width_ratios": [1, 1.4]})
        grid = np.zeros((len(impulses), len(phases)))
        for r in rows:
            grid[impulses.index(r["push_impulse_Ns"]), phases.index(r["push_phase"])] = 1.0 if r["clean"] else (
                0.0 if r["fell"] else 0.5)
        axes[0].imshow(grid, origin="lower", cmap="RdYlGn", vmin=0, vmax=1, aspect="auto")
        axes[0].set_xticks(range(len(phases)), [f"{100 * p:.0f}" for p in phases])
        axes[0].set_yticks(range(len(impulses)), [f"{j:+g}" for j in impulses])
        axes[0].set(xlabel="push onset, % of the stride after a right heel strike", ylabel="impulse (N s; + forward)",
                    title="Recovery (green clean, yellow faults, red fell)")
        for label, series in (extra or {}).items():
            axes[1].plot(series["time_s"], series["speed_m_s"], label=label, lw=1)
        axes[1].set(xlabel="time (s)", ylabel="hip forward velocity (m/s)", title="Recovery of speed after pushes")
        axes[1].legend(fontsize=7)
    elif study == "footslap":
        fig, axes = plt.subplots(1, 3, figsize=(14, 4.2))
        for k in sorted({r["contact_stiffness_scale"] for r in rows}, reverse=True):
            sub = [r for r in rows if r["contact_stiffness_scale"] == k]
            a = [r["contact_damping_s_m"] for r in sub]
            for ax, key, label in zip(axes, ("first_peak_bw", "loading_rate_bw_s", "double_support_pct"),
                                      ("first vertical peak (BW)", "loading rate (BW/s)", "double support (% stride)")):
                line, = ax.plot(a, [r[key] for r in sub], "-", label=f"k_v x {k:g}")
                for r in sub:
                    ax.plot(r["contact_damping_s_m"], r[key], "o" if r["clean"] else "x", color=line.get_color())
                ax.set(xlabel="volumetric damping a (s/m)", ylabel=label)
        targets = (1.3, 30.0, 15.0)
        for ax, t in zip(axes, targets):
            ax.axhline(t, color="0.5", ls="--", lw=1)
        axes[0].legend(fontsize=8)
        fig.suptitle("What softens the foot slap: softer and more damped feet, controller as tuned "
                     "(o clean, x not; dashed: issue 9's targets)", fontsize=10)
    else:  # perturb
        fig, ax = plt.subplots(figsize=(7, 4))
        names = ["clean", "fell", *FAULTS]
        counts = [result["clean"], result["fell"]] + [sum(r[k] > 0 for r in rows) for k in names[2:]]
        ax.bar(names, counts, color=["tab:green", "tab:red"] + ["tab:orange"] * len(FAULTS))
        ax.set(ylabel="walks", title=f"{result['total']} walks, Fourier coefficients x (1 +- "
                                     f"{rows[0]['perturbation_fraction'] if rows else 0:g}): walks with each fault")
    save(fig, path)


def push_recovery_series(settings=None, trajectories=None, impulse_Ns: float = 15.0) -> dict:
    """Speed of the unpushed walk and of walks pushed forward and backward at 0, 25, 50 and 75 % of the stride."""
    cases = [c for c in push_cases(settings, trajectories, impulses=(-impulse_Ns, impulse_Ns), phases=4)]
    out = {"unpushed": run_case(Case(), settings, trajectories, keep_series=True)["series"]}
    for c in cases:
        row = run_case(c, settings, trajectories, keep_series=True)
        out[f"{c.push_impulse_Ns:+g} N s at {100 * c.push_phase:.0f} %" + ("" if row["clean"] else " (not clean)")] = \
            row["series"]
    return out
