"""The honest step count: which touchdowns of a walk are steps, and which are scuffs, bounces or
stutters.

A foot is on the floor while any of its contact spheres touches it (the walk's contact events say
when). Each stay on the floor is a *contact*; the rules, from `[steps]` of data/walk.toml:

- a contact shorter than `min_stance_s` is a **scuff**: the swing foot brushing the floor, or a heel
  bouncing off it; it neither starts a stance nor ends a swing;
- a longer contact is a **stance**. Its touchdown is a heel strike only when the foot was in swing
  for at least `min_swing_s` since its previous stance (scuffs in between do not count as the end of
  the swing); a stance that starts sooner is a **bounce**: the foot lifted and came straight back,
  and its stance goes on;
- a heel strike is a **step** when the previous step was the other foot's; one by the same foot
  twice in a row is a **stutter** (the other foot never got off the floor and down again);
- a step whose time since the previous step lies outside `step_time_s` is **off rhythm**, and one
  whose foot never rose `min_clearance_m` above the floor in its swing **shuffles**;
- both feet off the floor together for longer than `max_flight_s` is a **flight**: walking has
  double support instead, so a gait with flights is running or hopping, not walking.

A walk is **clean** when it did not fall, made the steps it was asked for, and none of the above
happened. This is stricter than "any touchdown after an airborne moment", which counted a late-swing
scuff as a step; gait studies count steps as alternating heel strikes (e.g. Winter 2009,
Biomechanics and Motor Control of Human Movement, ch. 1: a stride is heel strike to heel strike of
the same foot, two steps of alternating feet).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

SIDES = ("r", "l")
# The GaitEvents lists of which any one entry makes a walk unclean, in the order reports give them.
FAULTS = ("scuffs", "bounces", "stutters", "off_rhythm", "shuffles", "flights")


@dataclass(frozen=True)
class StepRules:
    min_swing_s: float = 0.2
    min_stance_s: float = 0.1
    step_time_s: tuple = (0.3, 0.9)
    min_clearance_m: float = 0.005
    max_flight_s: float = 0.001

    @classmethod
    def from_settings(cls, settings: dict) -> "StepRules":
        s = settings["steps"]
        return cls(float(s["min_swing_s"]), float(s["min_stance_s"]), tuple(float(v) for v in s["step_time_s"]),
                   float(s["min_clearance_m"]), float(s["max_flight_s"]))


@dataclass
class GaitEvents:
    steps: list = field(default_factory=list)          # (time, side): alternating heel strikes
    toe_offs: list = field(default_factory=list)       # (time, side): a stance's end
    scuffs: list = field(default_factory=list)         # (time, side)
    bounces: list = field(default_factory=list)        # (time, side)
    stutters: list = field(default_factory=list)       # (time, side)
    off_rhythm: list = field(default_factory=list)     # (time, side, seconds since the previous step)
    shuffles: list = field(default_factory=list)       # (time, side, peak swing clearance in m)
    flights: list = field(default_factory=list)        # (time, seconds with both feet off the floor)
    swing_clearance_m: list = field(default_factory=list)  # per step, peak clearance of its swing (nan: unknown)
    swing_start: list = field(default_factory=list)    # per step, when its swing began (None: unknown)

    def faults(self) -> dict:
        return {name: len(getattr(self, name)) for name in FAULTS}

    def cut(self, t_end: float) -> "GaitEvents":
        """The events up to t_end (a walk's output stops at its last step)."""
        keep = [i for i, (t, _) in enumerate(self.steps) if t <= t_end + 1e-12]
        before = [[e for e in lst if e[0] <= t_end + 1e-12]
                  for lst in (self.toe_offs, self.scuffs, self.bounces, self.stutters, self.off_rhythm, self.shuffles,
                              self.flights)]
        return GaitEvents([self.steps[i] for i in keep], *before, [self.swing_clearance_m[i] for i in keep],
                          [self.swing_start[i] for i in keep])


def contacts(contact_names, ev_t, ev_i, ev_d, touching0) -> dict:
    """Per foot, its stays on the floor as [touchdown, lift-off] (lift-off None: still down at the
    end), from the contact events (contact index, direction < 0: touchdown) and which spheres touch
    at the start (a stay under way at the start begins at -inf)."""
    foot = {s: [i for i, c in enumerate(contact_names) if c.endswith(f"_{s}")] for s in SIDES}
    touching = {i: bool(touching0[i]) for i in range(len(contact_names))}
    out = {s: [] for s in SIDES}
    down = {}
    for s in SIDES:
        down[s] = any(touching[i] for i in foot[s])
        if down[s]:
            out[s].append([-np.inf, None])
    for t, k, d in zip(ev_t, ev_i, ev_d):
        k = int(k)
        if k >= len(contact_names):
            continue
        touching[k] = d < 0
        for s in SIDES:
            now = any(touching[i] for i in foot[s])
            if now and not down[s]:
                out[s].append([float(t), None])
            elif down[s] and not now:
                out[s][-1][1] = float(t)
            down[s] = now
    return out


def classify(stays: dict, t_end: float, rules: StepRules, start_side: str | None = "r") -> GaitEvents:
    """Steps and faults from the feet's stays on the floor (contacts()), the data ending at t_end.

    start_side: the foot whose heel strike the walk starts at (the previous step of the first one);
    None when unknown. A stay still open at t_end that has lasted less than min_stance_s is not yet
    anything (neither step nor scuff)."""
    ev = GaitEvents()
    ev.flights = _flights(stays, t_end, rules.max_flight_s)
    strikes = []  # (time, side, swing start)
    for s in SIDES:
        stance_end = None  # lift-off of the foot's last stance (None: no stance seen yet)
        for down, up in stays[s]:
            length = (up if up is not None else t_end) - down
            if length < rules.min_stance_s:
                if up is not None:  # ended short: a scuff; open and short: undecided yet
                    ev.scuffs.append((down, s))
                continue
            if up is not None:
                ev.toe_offs.append((up, s))
            if down == -np.inf:  # the stance the walk starts in
                stance_end = up
                continue
            if stance_end is not None and down - stance_end < rules.min_swing_s:
                ev.bounces.append((down, s))
            else:
                strikes.append((down, s, stance_end))
            stance_end = up
            if up is None:
                break
    strikes.sort()
    ev.toe_offs.sort()
    ev.scuffs.sort()
    ev.bounces.sort()
    previous_side, previous_t = start_side, (0.0 if start_side is not None else None)
    for t, s, swing_start in strikes:
        if s == previous_side:
            ev.stutters.append((t, s))
            continue
        if previous_t is not None:
            dt = t - previous_t
            if not rules.step_time_s[0] <= dt <= rules.step_time_s[1]:
                ev.off_rhythm.append((t, s, dt))
        ev.steps.append((t, s))
        ev.swing_start.append(swing_start)
        ev.swing_clearance_m.append(float("nan"))
        previous_side, previous_t = s, t
    return ev


def _flights(stays: dict, t_end: float, longest: float) -> list:
    """(start, duration) of the times both feet were off the floor for longer than `longest`."""
    spans = sorted((down, up if up is not None else t_end) for s in SIDES for down, up in stays[s])
    out, reach = [], None  # reach: the latest lift-off of the stays so far
    for down, up in spans:
        if reach is not None and down - reach > longest:
            out.append((reach, down - reach))
        reach = up if reach is None else max(reach, up)
    return out


def add_clearances(ev: GaitEvents, time_s: np.ndarray, foot_clearance: dict, rules: StepRules) -> None:
    """The peak clearance of each step's swing (its foot's lowest sphere, from the output rows), and
    the shuffles among them. A swing that began before the data (or whose start is unknown) is measured
    from the first row."""
    for k, ((t, s), start) in enumerate(zip(ev.steps, ev.swing_start)):
        a = 0 if start is None else int(np.searchsorted(time_s, start, side="right"))
        b = int(np.searchsorted(time_s, t, side="left"))
        if b <= a:
            continue  # no output row inside the swing: unknown, not a fault
        peak = float(np.max(foot_clearance[s][a:b]))
        ev.swing_clearance_m[k] = peak
        if peak < rules.min_clearance_m:
            ev.shuffles.append((t, s, peak))


def is_clean(ev: GaitEvents, fell: bool, steps_requested: int | None) -> tuple[bool, list[str]]:
    """Clean, and the reasons when not (in words)."""
    why = []
    if fell:
        why.append("fell")
    if steps_requested is not None and len(ev.steps) < steps_requested:
        why.append(f"{len(ev.steps)} of {steps_requested} steps")
    for name, n in ev.faults().items():
        if n:
            why.append(f"{n} {name.replace('_', ' ')}")
    return not why, why
