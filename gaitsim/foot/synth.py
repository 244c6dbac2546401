"""Synthetic stances whose truth is known: the recovery test of the errors-in-variables fit.

Every recording made here is SYNTHETIC and says so in its source line. The truth is the fit's own
base class (foot_rigid2: heel and metatarsal volumetric spheres, Coulomb friction; the package's C
laws), driven by a REAL ankle path from ../shared/data (CSU treadmill stances 1 and 2, Winter's
Appendix A stance), recorded through a lab's measurement chain drawn from the ranges a lab meets.

A smoothed real path does not carry the body weight on a rigid foot plausibly (its marker error
alone gives forces far from a stance), so the truth's kinematics are made by the fit itself: the
real stance fitted with plausible laws held (stiffness, damping, mu) and the sphere positions free,
on a coarser knot grid shifted against the fit's (20 ms, phase 5 ms; the fit uses 10 ms, phase 0),
so that the truth is not a member of the fit's own basis. Its forces then follow the real stance.

The lab (draw_lab): heel and metatarsal markers fixed in the foot, sampled at 100-200 Hz with a
random phase and 0.5-1 mm white noise, zero-lag Butterworth at 6-10 Hz, cubic resampling to the
200 Hz record; the ankle point and foot angle computed from the filtered markers, as the loaders
do. The plate: Fx, Fy, Mz at 1 kHz with 2-5 N noise and zero offsets, zero-lag Butterworth at
30-50 Hz, decimated; COP = x0 + Mz / Fy, with the moment about the plate's centre x0, blank where
the vertical force is under 2 % of body weight. The record keeps 0.1 s of swing on either side.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field, replace

import numpy as np
from scipy.interpolate import CubicSpline, make_smoothing_spline

from ..core.datafolder import data_dir
from . import eiv
from .chain import MeasurementChain
from .datasets import _foot_angle, _stances, foot_fixed_point, foot_local, load_csu_treadmill, load_winter_appendix_a
from .fit import G
from .recording import FootRecording

# Markers in the foot frame (its x-axis is the heel-to-metatarsal marker line, its origin the
# driving ankle point), and the swing kept on either side of the stance.
HEEL_MARKER = np.array([-0.06, -0.05])
META_MARKER = np.array([0.11, -0.05])
RECORD_MARGIN_S = 0.10
PATH_MARGIN_S = 0.20  # of the real path, for the lab's filter to settle
PATHS = ("csu1", "csu2", "winter")


@dataclass
class RealPath:
    """A real ankle path with swing on either side (ground frame), and its stance's forces."""
    name: str
    source: str
    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    phi: np.ndarray
    fx: np.ndarray
    fy: np.ndarray
    cop: np.ndarray  # NaN outside the recorded stance
    t_on: float
    t_off: float
    body_mass_kg: float

    @property
    def weight_n(self) -> float:
        return self.body_mass_kg * G


def _filled(v: np.ndarray) -> np.ndarray:
    v = v.copy()
    bad = ~np.isfinite(v)
    if bad.any():
        good = np.flatnonzero(~bad)
        v[bad] = np.interp(np.flatnonzero(bad), good, v[good])
    return v


def real_path(name: str, root=None) -> RealPath:
    """csu1, csu2 (CSU treadmill stances, belt motion removed) or winter (Appendix A), with swing."""
    root = root or data_dir()
    if name in ("csu1", "csu2"):
        rec = load_csu_treadmill(root, margin_s=0.0)[int(name[-1]) - 1]  # the stance alone: margins are added here
        path = root / "csu-hmc-leg2d-treadmill-walk" / "rawdata.txt"
        with path.open() as f:
            names = f.readline().lstrip("%").split()
        table = np.loadtxt(path, comments="%")
        col = {n: table[:, i] for i, n in enumerate(names)}
        t = col["TimeStamp"]
        sel = (t >= rec.time_s[0] - PATH_MARGIN_S - 1e-9) & (t <= rec.time_s[-1] + PATH_MARGIN_S + 1e-9)
        xy = lambda m: np.stack([col[f"{m}.PosX"], col[f"{m}.PosY"]], axis=1)  # noqa: E731
        local = foot_local(xy("RLM"), xy("RHEE"), xy("RMT5"))
        heel = np.stack([_filled(v) for v in xy("RHEE")[sel].T], axis=1)
        meta = np.stack([_filled(v) for v in xy("RMT5")[sel].T], axis=1)
        ankle = foot_fixed_point(heel, meta, local)
        ts = t[sel]
        # The truths keep the ground frame they were built in, so that recovery figures compare across
        # versions: the belt speed read from the malleolus (RLM) in mid-stance. (The loader now reads
        # it from RMT5, 4 cm/s faster, which the fit on the real stances prefers.) Any smooth path
        # serves a synthetic truth: its kinematics are made by make_truth.
        mids = [np.gradient(col["RLM.PosX"][a:b], t[a:b])[(b - a) // 3: 2 * (b - a) // 3]
                for a, b in _stances(col["FP2.ForY"], 50.0)]
        drift = float(np.nanmedian(np.concatenate(mids))) * (ts - ts[0])
        fy = np.nan_to_num(col["FP2.ForY"][sel])
        cop = np.interp(ts, rec.time_s, rec.cop_x_m, left=np.nan, right=np.nan) - drift
        return RealPath(name, "shared/data/csu-hmc-leg2d-treadmill-walk", ts, ankle[:, 0] - drift, ankle[:, 1],
                        _foot_angle(heel[:, 0], heel[:, 1], meta[:, 0], meta[:, 1]), np.nan_to_num(col["FP2.ForX"][sel]),
                        fy, cop, rec.time_s[0], rec.time_s[-1], rec.body_mass_kg)
    if name == "winter":
        (rec,) = load_winter_appendix_a(root, margin_s=0.0)
        folder = root / "winter-appendix-a"
        a1 = np.genfromtxt(folder / "A1_raw_marker_coordinates.csv", delimiter=",", names=True)
        xy = lambda m: np.stack([a1[f"{m}_x_cm"], a1[f"{m}_y_cm"]], axis=1) / 100  # noqa: E731
        heel, meta, marker = xy("heel"), xy("meta5"), xy("ankle")
        ankle = foot_fixed_point(heel, meta, foot_local(marker, heel, meta))
        t = np.arange(len(a1)) * float(np.median(np.diff(rec.time_s)))  # the file's times are rounded
        t_on, t_off = t[27], t[27] + rec.duration_s
        sel = (t >= t_on - PATH_MARGIN_S) & (t <= t_off + PATH_MARGIN_S)
        ts = t[sel]
        shifted = t_on + rec.time_s - rec.time_s[0]
        stance = (ts >= t_on) & (ts <= t_off)
        fx = np.where(stance, np.interp(ts, shifted, rec.grf_x_N), 0.0)
        fy = np.where(stance, np.interp(ts, shifted, rec.grf_y_N), 0.0)
        cop = np.interp(ts, shifted, rec.cop_x_m, left=np.nan, right=np.nan)
        return RealPath(name, "shared/data/winter-appendix-a", ts, ankle[sel, 0], ankle[sel, 1],
                        _foot_angle(heel[sel, 0], heel[sel, 1], meta[sel, 0], meta[sel, 1]), fx, fy, cop, t_on, t_off,
                        rec.body_mass_kg)
    raise ValueError(f"real path must be one of {PATHS}, got {name!r}")


@dataclass
class Truth:
    physics: eiv.Physics
    path: RealPath
    t: np.ndarray  # 1 kHz grid over the real path
    states: np.ndarray  # (n, 6)
    forces: np.ndarray  # (n, 3): Fx, Fy, moment about the world origin
    penetration: np.ndarray  # (n, 2)
    notes: dict = field(default_factory=dict)


def make_truth(path: RealPath, k_heel: float = 2.5e8, k_meta: float = 6e8, damping: float = 0.8, mu: float = 0.6,
               depths_m: tuple = (4e-3, 3e-3), effect=None) -> Truth:
    """Plausible laws held, the sphere positions and a smooth path fitted to the real stance.
    effect(physics) -> physics adds what the base lacks (a toe, a mid-foot sphere: concealed-effect
    truths); its parameters are held too, so the truth's path is the one that, with the effect,
    carries the real stance's forces."""
    smooth = [make_smoothing_spline(path.t, v)(path.t) for v in (path.x, path.y, path.phi)]
    d = eiv.StanceData(path.name, path.t, *smooth, path.fx, path.fy, path.cop, path.weight_n, None, 2e-3)
    guess, _ = eiv.data_guess([d], damping=damping)
    rh, rm = eiv.radii()
    c, s = np.cos(d.phi), np.sin(d.phi)
    stance = np.flatnonzero((d.t >= path.t_on) & (d.t <= path.t_off))
    heights = []
    for (lx, ly), radius, depth, share in ((guess.heel, rh, depths_m[0], 0.3), (guess.meta, rm, depths_m[1], 0.6)):
        i = stance[int(share * (len(stance) - 1))]  # the heel carries load at 30 % of stance, the metatarsal at 60 %
        heights.append(ly + float(radius - (d.y[i] + s[i] * lx + c[i] * ly) - depth))
    start = eiv.Physics(k_heel, k_meta, damping, mu, (round(guess.heel[0], 3), round(heights[0], 3)),
                        (round(guess.meta[0], 3), round(heights[1], 3)))
    if effect is not None:
        start = effect(start)
    held = tuple(n for n in start.names if n not in ("heel_x", "heel_y", "meta_x", "meta_y"))
    opt = eiv.EIVOptions(knot_spacing_s=0.020, knot_phase_s=0.005, sigma_correction_m=5e-3, sigma_correction_rad=0.05,
                         cop_sigma_m=0.01, fixed=held, force_sigma_n=(0.01 * path.weight_n,) * 2,
                         stage_nfev=(100, 150), ftol=1e-8, model=start.model)  # ftol: a truth runs on as far as these budgets go
    m = eiv.StanceModel(d, opt)
    # Not converged at these budgets, and which valley it stops in hangs on the machine's BLAS
    # (kernel and thread count). Measured on csu1: the heel 2 mm behind the ankle, 1.48 % BW of
    # normal force from the real stance, or pinned at its bound 20 mm ahead, 2.32 % BW. Starts moved
    # along the foot did not settle it (every start also unconverged, each machine its own ranking).
    res = eiv.staged_fit([m], start, opt)
    states = m.states(res.locals[0])
    if res.physics.toes:
        # The fit holds the toe's balance only to its residual's scale (eiv.TOE_BALANCE_SIGMA_NM); the
        # truth's toe moves as its joint makes it: integrated along the fitted hindfoot path.
        states = eiv.toe_motion(res.physics, m.tf, states, path.name)
    forces, pen = eiv.contact_forces(res.physics, states)
    forces = forces[:, :3]  # with toes, a fourth column: the toe's moment about the joint
    w = path.weight_n
    notes = {"truth_vs_real_normal_rmse_pct_bw": 100 * float(np.sqrt(np.mean((forces[m.iout, 1] - path.fy) ** 2))) / w,
             "truth_vs_real_friction_rmse_pct_bw": 100 * float(np.sqrt(np.mean((forces[m.iout, 0] - path.fx) ** 2))) / w,
             "peak_heel_mm": 1e3 * float(pen[:, 0].max()), "peak_meta_mm": 1e3 * float(pen[:, res.physics.contact_index("metatarsal")].max())}
    return Truth(res.physics, path, m.tf, states, forces, pen, notes)


@dataclass
class Lab:
    chain: MeasurementChain
    marker_sigma_m: float = 0.75e-3
    plate_sigma_n: float = 3.0  # white, per plate sample, Fx and Fy
    moment_sigma_nm: float = 0.5
    offset_n: tuple = (3.0, 8.0)  # zero offsets up to this, Fx and Fy
    record_rate_hz: float = 200.0


def draw_lab(rng: np.random.Generator) -> Lab:
    """A lab from the ranges of the foot-fit issue: marker rate 100-200 Hz, filter 6-10 Hz, noise
    0.5-1 mm; plate filter 30-50 Hz, noise 2-5 N, zero offsets up to 3 N (Fx) and 8 N (Fy)."""
    chain = MeasurementChain(marker_rate_hz=float(rng.choice([100.0, 120.0, 150.0, 200.0])),
                             marker_cutoff_hz=float(rng.uniform(6, 10)), force_cutoff_hz=float(rng.uniform(30, 50)))
    return Lab(chain, marker_sigma_m=float(rng.uniform(0.5e-3, 1.0e-3)), plate_sigma_n=float(rng.uniform(2, 5)))


def measure(truth: Truth, lab: Lab, rng: np.random.Generator, name: str, lag_s: float = 0.0) -> tuple[FootRecording, dict]:
    """The truth seen through the lab: a foot recording (SYNTHETIC, with the lab's chain in its
    header) and what the truth was (for the recovery bench, never for the fit). lag_s: the plate
    records the force of lag_s earlier (its clock behind the markers')."""
    ch, tf, st = lab.chain, truth.t, truth.states
    p = truth.path
    t_out = np.arange(p.t_on - RECORD_MARGIN_S, p.t_off + RECORD_MARGIN_S + 1e-9, 1.0 / lab.record_rate_hz)
    idx = np.clip(np.round((t_out - tf[0]) * ch.plate_rate_hz).astype(int), 0, len(tf) - 1)
    t_out = tf[idx]  # on the plate's grid
    # Markers over the whole window (the lab filters the trial, then the stance is cut).
    tm = np.arange(tf[0] + rng.uniform(0, 1 / ch.marker_rate_hz), tf[-1], 1 / ch.marker_rate_hz)
    pose = CubicSpline(tf, st[:, :3], axis=0)(tm)
    c, s = np.cos(pose[:, 2]), np.sin(pose[:, 2])
    markers = {}
    for key, (lx, ly) in (("heel", HEEL_MARKER), ("meta", META_MARKER)):
        xy = np.column_stack([pose[:, 0] + c * lx - s * ly, pose[:, 1] + s * lx + c * ly])
        markers[key] = ch.markers_to_record(tm, xy + rng.normal(0, lab.marker_sigma_m, xy.shape), t_out)
    angle = np.arctan2(markers["meta"][:, 1] - markers["heel"][:, 1], markers["meta"][:, 0] - markers["heel"][:, 0])
    ankle = foot_fixed_point(markers["heel"], markers["meta"], -HEEL_MARKER)
    # The plate reports its moment about its own centre x0, near the foot.
    x0 = float(np.round(np.median(st[:, 0]), 2))
    forces = truth.forces.copy() if not lag_s else lagged(tf, truth.forces, lag_s)
    forces[:, 2] -= x0 * forces[:, 1]
    noise = np.column_stack([rng.normal(0, lab.plate_sigma_n, len(tf)), rng.normal(0, lab.plate_sigma_n, len(tf)),
                             rng.normal(0, lab.moment_sigma_nm, len(tf))])
    offsets = np.array([rng.uniform(-1, 1) * lab.offset_n[0], rng.uniform(-1, 1) * lab.offset_n[1], 0.0])
    measured = ch.filter_forces(forces + noise + offsets, axis=0)[idx]
    clean = ch.filter_forces(forces, axis=0)[idx]
    fx, fy, mz = measured.T
    with np.errstate(invalid="ignore", divide="ignore"):
        cop = np.where(fy > 0.02 * p.weight_n, x0 + mz / fy, np.nan)
    meta = ch.header()
    meta.update(marker_noise_m=f"{lab.marker_sigma_m:.6g}", plate_origin_x_m=f"{x0:g}")
    rec = FootRecording(name, p.body_mass_kg, "right",
                        f"SYNTHETIC (gaitsim synth): a foot model driven by a real ankle path of {p.source}, "
                        "seen through a simulated lab", t_out, ankle[:, 0], ankle[:, 1], angle, fx, fy, cop, meta=meta,
                        notes=["synthetic: not a measurement"])
    rec.validate()
    w = p.weight_n
    fine = np.clip(np.round((t_out[0] + np.arange(int(round((t_out[-1] - t_out[0]) * ch.plate_rate_hz)) + 1)
                             / ch.plate_rate_hz - tf[0]) * ch.plate_rate_hz).astype(int), 0, len(tf) - 1)
    truth_out = {"physics": truth.physics, "offsets_N": offsets[:2].tolist(), "lab": asdict(replace(lab)),
                 "normal_noise_rms_pct_bw": 100 * float(np.sqrt(np.mean((fy - clean[:, 1] - offsets[1]) ** 2))) / w,
                 "friction_noise_rms_pct_bw": 100 * float(np.sqrt(np.mean((fx - clean[:, 0] - offsets[0]) ** 2))) / w,
                 "peak_heel_compression_mm": 1e3 * float(truth.penetration[fine, 0].max()),
                 "peak_meta_compression_mm": 1e3 * float(truth.penetration[fine, truth.physics.contact_index("metatarsal")].max()),
                 "states": st[fine], "clean_normal_N": clean[:, 1], "clean_moment_N_m": clean[:, 2]}
    return rec, truth_out


_TRUTHS: dict = {}


def truth_for(path_name: str) -> Truth:
    """The truth built on one real path (cached: a few seconds each)."""
    if path_name not in _TRUTHS:
        _TRUTHS[path_name] = make_truth(real_path(path_name))
    return _TRUTHS[path_name]


def null_case(path_name: str, seed: int) -> tuple[FootRecording, dict]:
    """One synthetic stance of the base class: the truth on `path_name`, a lab drawn from `seed`."""
    rng = np.random.default_rng(seed)
    return measure(truth_for(path_name), draw_lab(rng), rng, f"synthetic_{path_name}_{seed}")


def lagged(t: np.ndarray, forces: np.ndarray, lag_s: float) -> np.ndarray:
    """Forces as a plate lagging by lag_s records them: the force of t - lag_s at t."""
    return np.column_stack([np.interp(t - lag_s, t, f) for f in forces.T])


# Concealed effects: what a truth richer than the fit's base holds (gaitsim.diagnose names
# them). Their sizes are drawn from what a lab could meet; the laws of the truth are drawn too, so
# that no two cases share a foot.
EFFECTS = ("none", "midfoot", "toe", "damping_asymmetry", "rolling_resistance", "plate_lag")
# The detectability threshold: an effect moves the truth's own stance (the same path with and
# without it) by at least this in the normal force or the COP (RMS, the COP's weighted by the
# load); a smaller draw is drawn again.
DETECTABLE = {"normal_rms_pct_bw": 3.0, "cop_rms_mm": 5.0}
REDRAWS = 10
# And what the base cannot take up: the base (foot_rigid2, kinematics estimated) refitted to the
# recording, against the truth's noise-free plate signals (left_after_refit). A null case's refit
# leaves what the noise makes of the fit: 0.15-0.17 % BW and 0.6-1.0 mm on the CSU paths (seed 1),
# so an effect must leave twice that. On Winter's path the null's refit leaves 0.28 % BW and 3.8 mm
# of COP (its fit misses the truth there by more than elsewhere), above this threshold: a Winter
# case passes it more easily than it should. A size whose remainder is below it is drawn again,
# at most REFIT_DRAWS times (each costs a base fit), then the case is refused (Undetectable).
DETECTABLE_AFTER_REFIT = {"normal_rms_pct_bw": 0.3, "cop_rms_mm": 2.0}
REFIT_DRAWS = 3


class Undetectable(ValueError):
    """No size drawn for an effect on these paths leaves DETECTABLE_AFTER_REFIT after the base's refit."""


def draw_laws(rng: np.random.Generator) -> dict:
    """The truth's contact laws: stiffness, damping and friction drawn around the defaults."""
    return {"k_heel": float(np.exp(rng.uniform(np.log(1.5e8), np.log(4e8)))),
            "k_meta": float(np.exp(rng.uniform(np.log(4e8), np.log(9e8)))),
            "damping": float(rng.uniform(0.5, 1.0)), "mu": float(rng.uniform(0.5, 0.8))}


def draw_effect(effect: str, rng: np.random.Generator) -> dict:
    """The size of one effect. midfoot: a sphere under the arch, between 40 and 65 % of the way from
    the heel sphere to the metatarsal one, its lowest point 0.5-2.5 mm below the line under the
    two (a low arch carries in mid-stance); toe: a toe on an MTP spring of 10-40 N m/rad;
    damping_asymmetry: the recovering damping 6-15 times the compressing one (a pad that recovers
    slowly: the force falls ahead of the elastic law in push-off; a recovering damping below the
    compressing one moves a stance's force by under 1 % BW, measured at a fifth on csu1, and no lab
    resolves it); rolling_resistance: a rolling arm of 6-14 mm at every sphere; plate_lag: the
    plate's clock 8-20 ms behind or ahead of the markers'. effect_case redraws a size whose effect
    is below DETECTABLE."""
    if effect == "none":
        return {}
    if effect == "midfoot":
        return {"k_mid_N_m3": float(np.exp(rng.uniform(np.log(1.5e8), np.log(5e8)))),
                "along": float(rng.uniform(0.4, 0.65)), "below_sole_mm": float(rng.uniform(0.5, 2.5))}
    if effect == "toe":
        (tx, ty), _ = eiv.default_toe()
        return {"k_toe_N_m3": float(np.exp(rng.uniform(np.log(1e8), np.log(4e8)))),
                "k_mtp_N_m_rad": float(rng.uniform(10.0, 40.0)),
                "toe_centre_from_mtp_m": [float(tx + rng.uniform(-0.01, 0.01)), float(ty + rng.uniform(-0.002, 0.002))]}
    if effect == "damping_asymmetry":
        return {"restitution_damping_ratio": float(np.exp(rng.uniform(np.log(6.0), np.log(15.0))))}
    if effect == "rolling_resistance":
        return {"rolling_arm_mm": float(rng.uniform(6.0, 14.0))}
    if effect == "plate_lag":
        return {"plate_lag_s": float(rng.choice([-1.0, 1.0]) * rng.uniform(0.008, 0.020))}
    raise ValueError(f"effect must be one of {EFFECTS}, got {effect!r}")


def add_effect(effect: str, size: dict):
    """The transformation of the truth's start physics that puts the effect in (None: none)."""
    if effect == "midfoot":
        return lambda ph: ph.with_midfoot(size["k_mid_N_m3"],
                                          ph.midfoot_under_sole(size["along"], 1e-3 * size["below_sole_mm"]))
    if effect == "toe":
        return lambda ph: ph.with_toes(size["k_toe_N_m3"], size["k_mtp_N_m_rad"], tuple(size["toe_centre_from_mtp_m"]))
    if effect == "damping_asymmetry":
        return lambda ph: ph.with_restitution(size["restitution_damping_ratio"])
    if effect == "rolling_resistance":
        return lambda ph: ph.with_rolling(1e-3 * size["rolling_arm_mm"])
    return None


def effect_size(truth: Truth, effect: str, size: dict) -> dict:
    """How far the effect moves the truth's own signals (the same path with and without it): the
    stance's normal force and COP. What the base's corrections absorb is measured by the bench."""
    t, f = truth.t, truth.forces
    if effect == "none":
        other = f
    elif effect == "plate_lag":
        other = lagged(t, f, -size["plate_lag_s"])  # the unlagged plate, seen from the lagged one
    else:
        other, _ = eiv.contact_forces(truth.physics.base(), truth.states[:, [0, 1, 2, 4, 5, 6]] if truth.physics.toes
                                      else truth.states)
        other = other[:, :3]
    w = truth.path.weight_n
    stance = (t >= truth.path.t_on) & (t <= truth.path.t_off)
    loaded = stance & (f[:, 1] > 0.1 * w) & (other[:, 1] > 0.1 * w)
    with np.errstate(invalid="ignore", divide="ignore"):
        dcop = f[:, 2] / f[:, 1] - other[:, 2] / other[:, 1]
    return {"normal_rms_pct_bw": 100 * float(np.sqrt(np.mean((f[stance, 1] - other[stance, 1]) ** 2))) / w,
            "cop_rms_mm": _loaded_cop_rms_mm(dcop[loaded], f[loaded, 1] / w)}


def _loaded_cop_rms_mm(dcop: np.ndarray, load_bw: np.ndarray) -> float:
    """A COP difference's RMS (mm) weighted by the load (the normal force squared, as BW): under a
    light load the COP of any fit wanders by millimetres (a null case's refit on Winter's path:
    3.4 mm unweighted over the samples above a tenth of body weight)."""
    if not len(dcop):
        return 0.0
    return 1e3 * float(np.sqrt(np.sum(load_bw ** 2 * dcop ** 2) / np.sum(load_bw ** 2)))


def _truths_with(effect: str, path_names: list, laws: dict, rng: np.random.Generator) -> tuple[dict, list, list]:
    """One effect size, the truths it makes on each real path, and the effect on each; a size below
    DETECTABLE on any path is drawn again."""
    paths = [real_path(p) for p in path_names]
    for _ in range(REDRAWS):
        size = draw_effect(effect, rng)
        truths = [make_truth(p, **laws, effect=add_effect(effect, size)) for p in paths]
        on = [effect_size(t, effect, size) for t in truths]
        if effect == "none" or all(o["normal_rms_pct_bw"] >= DETECTABLE["normal_rms_pct_bw"]
                                   or o["cop_rms_mm"] >= DETECTABLE["cop_rms_mm"] for o in on):
            return size, truths, on
    raise RuntimeError(f"{effect} on {path_names}: no size drawn in {REDRAWS} tries moves every stance by {DETECTABLE}")


def left_after_refit(model: eiv.StanceModel, fit: eiv.LocalFit, clean: dict) -> dict:
    """What a refitted base leaves of an effect: its normal force (the fitted zero offset taken
    off) and COP against the truth's noise-free plate signals (measure's clean_*), RMS over the
    stance, the COP's weighted by the load (_loaded_cop_rms_mm), as effect_size measures both."""
    _, fy, moment, _, _ = model.predict(fit.physics, fit.locals[0])
    fy = fy - fit.locals[0][1]
    w = model.d.weight_n
    clean_fy = clean["clean_normal_N"]
    stance = clean_fy > 0.02 * w
    loaded = (clean_fy > 0.1 * w) & (fy > 0.1 * w)
    with np.errstate(invalid="ignore", divide="ignore"):
        dcop = moment / fy - clean["clean_moment_N_m"] / clean_fy  # both about the plate's origin
    return {"normal_rms_pct_bw": 100 * float(np.sqrt(np.mean((fy - clean_fy)[stance] ** 2))) / w,
            "cop_rms_mm": _loaded_cop_rms_mm(dcop[loaded], clean_fy[loaded] / w)}


def refit_base(recs: list[FootRecording]) -> tuple[list, eiv.LocalFit]:
    """The diagnosis's base refitted to these recordings, as it fits them (polished)."""
    opt = eiv.EIVOptions()
    fit = eiv.fit_stances(recs, opt, polish=False)
    return fit.models, eiv.polished(fit.models, fit, opt)


def _left_after_refits(recs: list[FootRecording], outs: list[dict]) -> list[dict]:
    """left_after_refit of each recording, the base refitted to it alone."""
    left = []
    for rec, out in zip(recs, outs):
        models, base = refit_base([rec])
        left.append(left_after_refit(models[0], base, out))
    return left


def detectable_after_refit(left: dict) -> bool:
    return (left["normal_rms_pct_bw"] >= DETECTABLE_AFTER_REFIT["normal_rms_pct_bw"]
            or left["cop_rms_mm"] >= DETECTABLE_AFTER_REFIT["cop_rms_mm"])


def absorbed(on_truth: dict, left: dict) -> dict:
    """The share of an effect the base's refit takes up, per signal (percent of its size on the truth's path)."""
    return {k: round(100 * max(0.0, 1 - left[k] / on_truth[k]), 1) if on_truth[k] > 0 else None for k in left}


def effect_case(effect: str, path_name: str, seed: int, refit_check: bool = True) -> tuple[FootRecording, dict]:
    """One SYNTHETIC stance with a concealed effect (or none): laws, effect size and lab drawn from
    the seed, the truth built on a real path with the effect in it. The recording never says which
    effect it holds; the returned key does (for gaitsim synth's key file and the bench), with what
    the base's refit leaves of the effect and how much of it the refit absorbs. refit_check: a
    size the refit takes up below DETECTABLE_AFTER_REFIT is drawn again (Undetectable after
    REFIT_DRAWS); without it only the truth's own rule (DETECTABLE) holds and no base is fitted."""
    if effect not in EFFECTS:
        raise ValueError(f"effect must be one of {EFFECTS}, got {effect!r}")
    rng = np.random.default_rng([seed, PATHS.index(path_name), EFFECTS.index(effect)])
    laws = draw_laws(rng)
    tried = []
    for _ in range(REFIT_DRAWS):
        size, (truth,), (on_truth,) = _truths_with(effect, [path_name], laws, rng)
        lab = draw_lab(rng)
        rec, out = measure(truth, lab, rng, f"stance_{rng.integers(1 << 30):09d}", lag_s=size.get("plate_lag_s", 0.0))
        key = {"effect": effect, "size": size, "laws": laws, "path": path_name, "seed": seed,
               "effect_on_truth": on_truth, "truth_physics": truth.physics.as_dict(),
               "truth_vs_real": truth.notes, "lab": out["lab"], "offsets_N": out["offsets_N"],
               "normal_noise_rms_pct_bw": out["normal_noise_rms_pct_bw"]}
        if not refit_check or effect == "none":
            return rec, key
        (left,) = _left_after_refits([rec], [out])
        key.update(left_after_refit=left, absorbed_pct=absorbed(on_truth, left))
        if detectable_after_refit(left):
            return rec, key
        tried.append((size, left, key["absorbed_pct"]))
    raise Undetectable(f"{effect} on {path_name} (seed {seed}): every size drawn is taken up by the base's refit below "
                       f"{DETECTABLE_AFTER_REFIT}: " + "; ".join(f"{sz} leaves {lf} (absorbed {ab} %)" for sz, lf, ab in tried))


def subject_case(effect: str, path_names: list, seed: int, refit_check: bool = True) -> tuple[list[FootRecording], dict]:
    """Several SYNTHETIC stances of one subject: one foot (laws and effect drawn from the seed)
    driven along each real path, each stance seen through its own lab draw (the same plate lag on
    all: one lab's clocks), the recordings sharing a `# subject:` header and nothing else. With
    refit_check, the effect must be left after the base's refit on one stance at least (each
    stance refitted alone, as effect_case does)."""
    if effect not in EFFECTS:
        raise ValueError(f"effect must be one of {EFFECTS}, got {effect!r}")
    unknown = [p for p in path_names if p not in PATHS]
    if unknown or len(path_names) < 2:
        raise ValueError(f"a subject needs two or more real paths of {PATHS}, got {path_names}")
    rng = np.random.default_rng([seed, 1000 + sum(1 << PATHS.index(p) for p in path_names), EFFECTS.index(effect)])
    laws = draw_laws(rng)
    tried = []
    for _ in range(REFIT_DRAWS):
        size, truths, on = _truths_with(effect, list(path_names), laws, rng)
        subject = f"subject_{rng.integers(1 << 30):09d}"
        recs, labs, outs = [], [], []
        for truth in truths:
            rec, out = measure(truth, draw_lab(rng), rng, f"stance_{rng.integers(1 << 30):09d}",
                               lag_s=size.get("plate_lag_s", 0.0))
            rec.subject = subject
            recs.append(rec)
            labs.append(out["lab"])
            outs.append(out)
        key = {"effect": effect, "size": size, "laws": laws, "paths": list(path_names), "seed": seed, "subject": subject,
               "effect_on_truth": on, "truth_physics": [t.physics.as_dict() for t in truths], "labs": labs}
        if not refit_check or effect == "none":
            return recs, key
        left = _left_after_refits(recs, outs)
        key.update(left_after_refit=left, absorbed_pct=[absorbed(o, lf) for o, lf in zip(on, left)])
        if any(detectable_after_refit(lf) for lf in left):
            return recs, key
        tried.append((size, left))
    raise Undetectable(f"{effect} on {list(path_names)} (seed {seed}): every size drawn is taken up by the base's refit "
                       f"below {DETECTABLE_AFTER_REFIT} on every stance: " + "; ".join(f"{sz} leaves {lf}" for sz, lf in tried))
