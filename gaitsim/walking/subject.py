"""Walking settings for any subject and any speed, from the ones tuned for the reference subject.

**Size: dynamic similarity.** Two walkers of different size move alike when their Froude numbers
v^2 / (g L) agree (Alexander & Jayes 1983, J. Zool. 201:135-152); Hof (1996, Gait Posture 3:222-223)
gives the scale factors that make gait data of different subjects comparable: with L the ratio of
heights (every segment scales with height in Winter's anthropometrics) and M the ratio of masses,
lengths scale by L, times by sqrt(L), speeds by sqrt(L), forces by M and moments by M L. So a
controller that walks the reference subject walks a similar subject with
- joint and trunk stiffnesses (N m/rad) and torque limits times M L, dampings (N m s/rad) times
  M L^1.5;
- the gait period, the speed low-pass time, the start's ramp and standing time and every time of
  the step rules times sqrt(L); the
  target and initial speeds times sqrt(L) (the same Froude number, so the preferred speed of a
  1.5 m subject is 91 % of the 1.8 m one's); gains per m/s divided by sqrt(L), per rad/s times
  sqrt(L) (the standing balance's per m by L); the fall height and the clearance rule times L.
- The feet's contact laws are material, not scaled: the starting penetration is the one at which
  the law carries M times the reference's load on spheres L times as large (volumetric: force about
  k_v pi R d^2, so d times sqrt(M / L); Hunt-Crossley force k d^e: d times M^(1/e)).
Joint angles (the Fourier trajectories) are dimensionless and stay.

**Speed.** Humans walk faster with both longer and quicker strides. Alexander (1984, Am. Sci.
72:348-354) fits relative stride length lambda / h = 2.3 (v^2 / g h)^0.3 across people and speeds:
at one size, stride length grows as v^0.6 and so the period shrinks as v^-0.4. A walk asked for
speed V (relative to the similar speed V_ref of the reference walk) therefore gets the period times
(V / V_ref)^-0.4 and its hip excursion (the harmonics of the hip trajectory: stride length is
about proportional to them) times (V / V_ref)^0.6 (`[speed_scaling] stride_exponent` of the walk
settings, 0.6 by default); the set lean moves by `pitch_per_speed` (V - V_ref) (ours: the lean the
walk needs at another speed), and the velocity controller corrects the rest.

**Beyond the reference gait's speed.** Scaling alone reaches neither end. The Winter fit (the
default gait before the human-like one) scaled to 1.4 / 1.5 / 1.6 m/s walked 1.33 / 1.39 / 1.44
m/s, whatever the stride exponent (0 to 0.6, measured); the human-like gait scaled to 0.8 / 0.9 /
1.6 m/s walks 0.67 (a scuff) / 0.88 (a bounce) / 1.49, and its slow heel strikes lose their
softness (peak loading rate 105 BW/s at 0.9 m/s, 26 at its own speed), where humans load the foot
more gently the slower they walk (Nilsson & Thorstensson 1989, Acta Physiol. Scand. 136:217-227).
A gait's joint patterns are those of its own speed, and humans change them with speed (larger knee
flexion in swing and at loading, a stronger push-off when faster; Lelas et al. 2003, Gait Posture
17:106-112). So the default walk carries two companions, gaits searched for 0.8 and for 1.6 m/s
with the same gains (`gaitsim/data/trajectories_slow.toml` and `trajectories_fast.toml`, their
headers say how), and a walk asked for a Froude-similar speed between the reference gait's and a
companion's takes their Fourier coefficients and periods in proportion to its speed (`faster` and
`slower` of for_speed); beyond a companion's speed that gait is scaled as above.
"""
from __future__ import annotations

import copy
import math
from dataclasses import replace

from .trajectories import Trajectories

def size_ratios(body_mass_kg: float, height_m: float, settings: dict) -> tuple[float, float]:
    ref = settings["subject"]
    return body_mass_kg / ref["body_mass_kg"], height_m / ref["height_m"]


def preferred_speed(settings: dict, height_m: float) -> float:
    """The reference walk's target speed at the same Froude number (m/s)."""
    return settings["velocity"]["speed_target"] * math.sqrt(height_m / settings["subject"]["height_m"])


def scale_settings(settings: dict, body_mass_kg: float, height_m: float, contact_exponent: float) -> dict:
    """The walk settings for a subject of this mass and height (module docstring). contact_exponent:
    how the foot's contact force grows with depth (2 for volumetric spheres, e for Hunt-Crossley)."""
    M, L = size_ratios(body_mass_kg, height_m, settings)
    out = copy.deepcopy(settings)
    T = math.sqrt(L)  # time
    j = out["joints"]
    j["kp"] = [v * M * L for v in j["kp"]]
    j["kd"] = [v * M * L * T for v in j["kd"]]
    j["tau_max"] = [v * M * L for v in j["tau_max"]]
    out["trunk"]["kp"] *= M * L
    out["trunk"]["kd"] *= M * L * T
    out["balance"]["rate_gain"] *= T
    v = out["velocity"]
    v["speed_target"] *= T
    v["gain"] /= T
    v["integral_gain"] /= L  # rad per m of integrated error: E scales as a length
    out["placement"]["gain"] /= T
    out["phase_reset"]["rate"] /= T
    v["tau"] *= T
    out["fall"]["hip_min"] *= L
    ini = out["initial"]
    ini["speed"] *= T
    ini["trunk_pitch_rate"] /= T
    # Load M times larger on spheres L times larger: volumetric d^2 R ~ load, so d ~ sqrt(M / L).
    if contact_exponent == 2.0:
        ini["penetration"] *= math.sqrt(M / L)
    else:
        ini["penetration"] *= M ** (1.0 / contact_exponent)
    stand = out["standing"]
    for key in ("ramp_s", "quiet_s"):
        stand[key] *= T
    stand["com_gain"] /= L  # rad per m
    stop = out["stopping"]
    for key in ("ramp_s", "duration_s", "rest_speed_m_s"):  # two times and a speed: each times sqrt(L)
        stop[key] *= T
    stand["speed_gain"] /= T  # rad per m/s
    st = out["steps"]
    st["min_swing_s"] *= T
    st["min_stance_s"] *= T
    st["max_flight_s"] *= T
    st["step_time_s"] = [x * T for x in st["step_time_s"]]
    st["min_clearance_m"] *= L
    out["subject"] = {"body_mass_kg": float(body_mass_kg), "height_m": float(height_m)}
    return out


def period_for(traj: Trajectories, settings: dict, height_m: float) -> float:
    """The reference trajectories' period at this subject's size (times sqrt(L))."""
    return traj.period_s * math.sqrt(height_m / settings["subject"]["height_m"])


def for_speed(settings: dict, traj: Trajectories, speed_m_s: float, similar_speed_m_s: float,
              faster: Trajectories | None = None, slower: Trajectories | None = None) -> tuple[dict, Trajectories]:
    """Settings and trajectories for a walk at `speed_m_s`, from those of a walk that goes at
    `similar_speed_m_s` (module docstring: period times r^-0.4, hip harmonics times r^0.6, r their
    ratio). The starting speed scales with r as well. `faster`: a gait searched for a higher speed
    with these settings (its `speed_m_s` against `traj.speed_m_s` says how much higher, at the
    reference size); a walk between the two speeds blends the two gaits, each scaled to it.
    `slower`: the same below the reference speed, with a gait searched for a lower one."""
    exponent = settings["speed_scaling"]["stride_exponent"]
    if not (isinstance(speed_m_s, (int, float)) and math.isfinite(speed_m_s) and 0.2 <= speed_m_s <= 3.0):
        raise ValueError(f"speed must be 0.2 to 3 m/s (walking), got {speed_m_s!r}")
    r = speed_m_s / similar_speed_m_s
    out = copy.deepcopy(settings)
    out["velocity"]["speed_target"] = float(speed_m_s)
    out["velocity"]["pitch_set0"] += settings["speed_scaling"]["pitch_per_speed"] * (speed_m_s - similar_speed_m_s)
    out["initial"]["speed"] *= r
    scaled = _stride_scaled(traj, r, exponent)
    for c, above in ((faster, True), (slower, False)):
        if c is not None and not (c.speed_m_s > traj.speed_m_s if above else c.speed_m_s < traj.speed_m_s):
            raise ValueError(f"the {'faster' if above else 'slower'} gait ({c.source}) goes at {c.speed_m_s} m/s, not "
                             f"{'above' if above else 'below'} the reference gait's {traj.speed_m_s} m/s")
    companion = faster if r > 1.0 else slower
    w = companion_share(traj, companion, r)
    if w > 0.0:
        scaled = blend(scaled, _stride_scaled(companion, r / (companion.speed_m_s / traj.speed_m_s), exponent), w)
    return out, replace(scaled, speed_m_s=float(speed_m_s))


def companion_share(traj: Trajectories, companion: Trajectories | None, r: float) -> float:
    """How much of a companion gait (one searched for another speed) a walk r times the reference
    gait's speed takes (0 to 1): the faster companion's above the reference speed, the slower's
    below it, in proportion to the speed, all of it at the companion's speed and beyond."""
    if companion is None or r == 1.0:
        return 0.0
    r_c = companion.speed_m_s / traj.speed_m_s
    if (r > 1.0) != (r_c > 1.0) or r_c == 1.0:
        return 0.0  # a companion on the other side of the reference speed from the walk's
    return min(1.0, (r - 1.0) / (r_c - 1.0))


def _stride_scaled(traj: Trajectories, r: float, exponent: float) -> Trajectories:
    """A gait r times faster: the hip's harmonics times r^exponent, the period times r^(exponent - 1)."""
    hip = traj.series["hip"]
    series = dict(traj.series)
    series["hip"] = replace(hip, a=hip.a * r ** exponent, b=hip.b * r ** exponent)
    return replace(traj, series=series, period_s=traj.period_s * r ** (exponent - 1.0))


def blend(a: Trajectories, b: Trajectories, w: float) -> Trajectories:
    """(1 - w) of gait a and w of gait b: every Fourier coefficient, the period, the toe-off phase and
    the swing ankle's bump in proportion (the series share their phase: 0 at right heel contact);
    the data source stays a's. w = 0 returns a itself, w = 1 b itself."""
    if w <= 0.0:
        return a
    if w >= 1.0:
        return b
    mix = lambda x, y: (1.0 - w) * x + w * y  # noqa: E731
    series = {j: replace(s, c0=float(mix(s.c0, b.series[j].c0)), a=mix(s.a, b.series[j].a), b=mix(s.b, b.series[j].b))
              for j, s in a.series.items()}
    return replace(a, series=series, period_s=float(mix(a.period_s, b.period_s)),
                   toe_off_phase=float(mix(a.toe_off_phase, b.toe_off_phase)),
                   swing_ankle_bump_deg=float(mix(a.swing_ankle_bump_deg, b.swing_ankle_bump_deg)))
