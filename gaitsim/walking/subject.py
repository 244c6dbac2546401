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


def for_speed(settings: dict, traj: Trajectories, speed_m_s: float, similar_speed_m_s: float
              ) -> tuple[dict, Trajectories]:
    """Settings and trajectories for a walk at `speed_m_s`, from those of a walk that goes at
    `similar_speed_m_s` (module docstring: period times r^-0.4, hip harmonics times r^0.6, r their
    ratio). The starting speed scales with r as well."""
    exponent = settings["speed_scaling"]["stride_exponent"]
    if not (isinstance(speed_m_s, (int, float)) and math.isfinite(speed_m_s) and 0.2 <= speed_m_s <= 3.0):
        raise ValueError(f"speed must be 0.2 to 3 m/s (walking), got {speed_m_s!r}")
    r = speed_m_s / similar_speed_m_s
    out = copy.deepcopy(settings)
    out["velocity"]["speed_target"] = float(speed_m_s)
    out["velocity"]["pitch_set0"] += settings["speed_scaling"]["pitch_per_speed"] * (speed_m_s - similar_speed_m_s)
    out["initial"]["speed"] *= r
    hip = traj.series["hip"]
    series = dict(traj.series)
    series["hip"] = replace(hip, a=hip.a * r ** exponent, b=hip.b * r ** exponent)
    period = traj.period_s * r ** (exponent - 1.0)
    return out, replace(traj, series=series, period_s=period, speed_m_s=float(speed_m_s))
