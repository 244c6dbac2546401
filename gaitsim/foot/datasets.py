"""Loaders for the recordings in ../shared/data: each turns one lab's files into foot recordings
(one stance each, in the gaitsim format of recording.py). Each loader's docstring says how its
stances are cut, where the ankle comes from and what was estimated (body mass, belt velocity).
"""
from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np

from ..core.datafolder import consecutive_frames, data_dir, read_table, read_text
from .recording import FootRecording, RecordingError


# Every loader keeps this much swing on either side of a stance: the plate's zero offsets and noise
# are read there, and a fit sees the foot arrive and leave (its corrections are not pinned at the
# first loaded sample). Measured on csu-hmc-leg2d-treadmill-walk, kinematics estimated: without it
# the fit started from a heel already carrying 0.14 BW and its held-out normal force missed by 15 % BW.
SWING_MARGIN_S = 0.1


def _with_margin(on: int, off: int, n: int, rate_hz: float, margin_s: float) -> slice:
    """[on, off) widened by margin_s of swing on each side, within the n samples of the data."""
    m = int(round(margin_s * rate_hz))
    return slice(max(0, on - m), min(n, off + m))


def _cop_where_loaded(cop: np.ndarray, fy: np.ndarray, threshold_n: float) -> np.ndarray:
    """The COP, blank (NaN) where the vertical force is below threshold_n and cannot define it."""
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(fy > threshold_n, cop, np.nan)


def _foot_angle(heel_x, heel_y, meta_x, meta_y):
    return np.arctan2(meta_y - heel_y, meta_x - heel_x)


# Every loader drives the foot by a point fixed in the foot: a rigid driven foot moves with its
# heel-to-metatarsal line, and a malleolus marker rides on the shank. Measured on the recordings
# (leave-one-out, foot_rigid2, volumetric): the foot-fixed ankle cut the held-out normal-force RMSE
# on csu-hmc-leg2d-treadmill-walk from 14.8 to 10.3 % BW and the COP RMSE on opensim-rajagopal-walk-run
# from 6.4 to 5.4 cm, with smaller pad compressions on both.
def foot_fixed_point(heel: np.ndarray, meta: np.ndarray, local: np.ndarray) -> np.ndarray:
    """The point at `local` (m, along and normal to the heel-to-metatarsal line, from the heel
    marker) of a foot whose markers are heel and meta (n, 2)."""
    ang = np.arctan2(meta[:, 1] - heel[:, 1], meta[:, 0] - heel[:, 0])
    c, s = np.cos(ang), np.sin(ang)
    return np.stack([heel[:, 0] + c * local[0] - s * local[1], heel[:, 1] + s * local[0] + c * local[1]], axis=1)


def foot_local(point: np.ndarray, heel: np.ndarray, meta: np.ndarray) -> np.ndarray:
    """The mean position of a marker (n, 2) in the heel-to-metatarsal foot frame, over finite frames."""
    ok = np.isfinite(point).all(axis=1) & np.isfinite(heel).all(axis=1) & np.isfinite(meta).all(axis=1)
    ang = np.arctan2(meta[ok, 1] - heel[ok, 1], meta[ok, 0] - heel[ok, 0])
    d = point[ok] - heel[ok]
    return np.array([np.mean(np.cos(ang) * d[:, 0] + np.sin(ang) * d[:, 1]),
                     np.mean(-np.sin(ang) * d[:, 0] + np.cos(ang) * d[:, 1])])


def _cluster_poses(markers: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Planar rotations (n, 2, 2) and centroids (n, 2) of a marker cluster (n, k, 2), relative to
    its mean shape (least-squares fit per frame)."""
    shape = markers.mean(axis=0)
    a = shape - shape.mean(axis=0)
    centroid = markers.mean(axis=1)
    b = markers - centroid[:, None, :]
    dot = np.einsum("kj,nkj->n", a, b)
    cross = np.einsum("k,nk->n", a[:, 0], b[:, :, 1]) - np.einsum("k,nk->n", a[:, 1], b[:, :, 0])
    th = np.arctan2(cross, dot)
    rot = np.stack([np.stack([np.cos(th), -np.sin(th)], -1), np.stack([np.sin(th), np.cos(th)], -1)], axis=1)
    return rot, centroid


def functional_joint_centre(proximal: np.ndarray, distal: np.ndarray) -> tuple[np.ndarray, float]:
    """The planar joint centre of two marker clusters (n, k, 2): the point that moves with both,
    by linear least squares (SCoRE; Ehrig et al. 2006, J Biomech 39:2798). Returns its track as a
    point fixed in the distal cluster (n, 2; NaN where that cluster is incomplete), and the RMS
    distance (m) between the two clusters' estimates of it."""
    track = np.full((len(distal), 2), np.nan)
    has_d = np.isfinite(distal).all(axis=(1, 2))
    both = has_d & np.isfinite(proximal).all(axis=(1, 2))
    if both.sum() < 3:
        raise RecordingError("functional joint centre: fewer than 3 frames with both marker clusters")
    rd, cd = _cluster_poses(distal[has_d])
    rp, cp = _cluster_poses(proximal[both])
    in_both = both[has_d]
    a = np.concatenate([rp, -rd[in_both]], axis=2).reshape(-1, 4)
    x = np.linalg.lstsq(a, (cd[in_both] - cp).reshape(-1), rcond=None)[0]
    track[has_d] = np.einsum("nij,j->ni", rd, x[2:]) + cd
    from_p = np.einsum("nij,j->ni", rp, x[:2]) + cp
    residual = float(np.sqrt(np.mean(np.sum((from_p - track[both]) ** 2, axis=1))))
    return track, residual


WINTER_FRAMES = 106  # winter-appendix-a/PROVENANCE.md


def load_winter_appendix_a(root: Path | None = None, margin_s: float = SWING_MARGIN_S) -> list[FootRecording]:
    """Winter (2009) Appendix A, right stance: heel contact (frame 28) to the last frame with load
    (frame 69), with margin_s of swing either side. Foot from the raw heel and 5th metatarsal markers (A1, cm -> m); the ankle is the
    point fixed in that foot at the ankle marker's mean position over the trial (A1); ground
    reaction and COP from A5. Body mass 56.7 kg (PROVENANCE.md)."""
    folder = (root or data_dir()) / "winter-appendix-a"
    m = int(round(margin_s * 69.9))
    tables = {}
    for key, name, columns in (
            ("a1", "A1_raw_marker_coordinates.csv", [f"{mk}_{c}_cm" for mk in ("heel", "meta5", "ankle") for c in "xy"]),
            ("a2", "A2_filtered_marker_kinematics.csv", ["time_s"]),
            ("a5", "A5_reaction_forces_moments.csv", ["foot_ground_Rx_N", "foot_ground_Ry_N", "ground_CoP_x_m"])):
        table, lines = read_table(folder / name, ["frame"] + columns, "a table of Winter's Appendix A")
        # all of the trial, not only the stance: the ankle marker's mean is taken over every frame
        consecutive_frames(table["frame"], lines, folder / name, last=WINTER_FRAMES)
        tables[key] = table
    a1, a2, a5 = tables["a1"], tables["a2"], tables["a5"]
    xy = lambda m: np.stack([a1[f"{m}_x_cm"], a1[f"{m}_y_cm"]], axis=1) / 100  # noqa: E731
    heel, meta, marker = xy("heel"), xy("meta5"), xy("ankle")
    ankle = foot_fixed_point(heel, meta, foot_local(marker, heel, meta))
    frames = np.arange(max(1, 28 - m), min(WINTER_FRAMES, 69 + m) + 1)
    pick = lambda table: np.searchsorted(table["frame"], frames)  # noqa: E731
    i1, i2, i5 = pick(a1), pick(a2), pick(a5)
    rec = FootRecording(
        name="winter_appendix_a_right_1", body_mass_kg=56.7, side="right",
        source="shared/data/winter-appendix-a (Winter 2009, Appendix A; frames 28-69)",
        time_s=a2["time_s"][i2].astype(float), ankle_x_m=ankle[i1, 0], ankle_y_m=ankle[i1, 1],
        foot_angle_rad=_foot_angle(heel[i1, 0], heel[i1, 1], meta[i1, 0], meta[i1, 1]),
        grf_x_N=a5["foot_ground_Rx_N"][i5].astype(float), grf_y_N=a5["foot_ground_Ry_N"][i5].astype(float),
        cop_x_m=_cop_where_loaded(a5["ground_CoP_x_m"][i5].astype(float), a5["foot_ground_Ry_N"][i5].astype(float), 1.0),
        extra={"ankle_marker_x_m": marker[i1, 0], "ankle_marker_y_m": marker[i1, 1]},
        notes=["foot from the raw (unfiltered) heel and meta5 markers; ankle foot-fixed at the ankle marker's mean",
               f"frames {frames[0]}-{frames[-1]}: the stance and {margin_s:g} s of swing either side"])
    rec.validate()
    return [rec]


def _stances(fy: np.ndarray, threshold: float) -> list[tuple[int, int]]:
    """[on, off) index ranges where fy exceeds threshold, only those that start and end in the data."""
    loaded = fy > threshold
    on, out = None, []
    for i in range(1, len(fy)):
        if loaded[i] and not loaded[i - 1]:
            on = i
        elif not loaded[i] and loaded[i - 1] and on is not None:
            out.append((on, i))
            on = None
    return out


def load_csu_treadmill(root: Path | None = None, threshold_n: float = 50.0, max_gap: int = 5,
                       margin_s: float = SWING_MARGIN_S) -> list[FootRecording]:
    """CSU HMC leg2d treadmill walk, right foot, 100 Hz: each complete stance (FP2 Fy above
    threshold_n, not cut by the file's ends), with margin_s of swing either side. Ankle = lateral malleolus (RLM); foot angle from RHEE
    to RMT5; COP x = MomZ / ForY (PROVENANCE.md). Marker gaps of at most max_gap samples (50 ms:
    the stance foot rides the belt at nearly constant velocity, so a line is close) are filled
    linearly and noted; a stance with a longer gap is skipped with a warning. Body mass 67.2 kg.
    Treadmill: the belt velocity is estimated from the data and written as ground_velocity_x_m_s."""
    folder = (root or data_dir()) / "csu-hmc-leg2d-treadmill-walk"
    path = folder / "rawdata.txt"
    lines = read_text(path, what="the CSU rawdata table").splitlines()
    names = lines[0].lstrip("%").split() if lines else []
    col = _named_columns(path, names, _loadtxt(path, lines, comments="%"))
    t, fy = col["TimeStamp"], col["FP2.ForY"]
    stances = _stances(fy, threshold_n)
    # The belt speed is not documented: the backward speed of the marker nearest the sole (RMT5) in
    # mid-stance (the middle third of each stance, foot flat on the belt) estimates it. The malleolus
    # sits 7 cm higher and the foot still rolls: its speed was 4 cm/s short of RMT5's, an error the
    # estimated-kinematics fit found as a drift of the path (measured, 2 stances).
    mids = [np.gradient(col["RMT5.PosX"][a:b], t[a:b])[(b - a) // 3: 2 * (b - a) // 3] for a, b in stances]
    belt = float(np.nanmedian(np.concatenate(mids))) if mids else 0.0
    xy = lambda m: np.stack([col[f"{m}.PosX"], col[f"{m}.PosY"]], axis=1)  # noqa: E731
    ankle_local = foot_local(xy("RLM"), xy("RHEE"), xy("RMT5"))
    out = []
    for k, (a, b) in enumerate(stances, start=1):
        sl = _with_margin(a, b, len(t), 100.0, margin_s)
        notes = [f"stance {k}: FP2.ForY > {threshold_n:g} N from t = {t[a]:.2f} to {t[b - 1]:.2f} s; "
                 f"recorded from {t[sl.start]:.2f} to {t[sl.stop - 1]:.2f} s"]
        cols = {}
        skip = False
        for key in ("RLM.PosX", "RLM.PosY", "RHEE.PosX", "RHEE.PosY", "RMT5.PosX", "RMT5.PosY"):
            v = col[key][sl].copy()
            bad = ~np.isfinite(v)
            if bad.any():
                runs = np.diff(np.concatenate([[0], bad.astype(int), [0]]))
                longest = int(np.max(np.flatnonzero(runs == -1) - np.flatnonzero(runs == 1)))
                if longest > max_gap or bad[0] or bad[-1]:
                    warnings.warn(f"{path}: stance {k}: column '{key}' has a gap of {longest} samples: stance skipped",
                                  stacklevel=2)
                    skip = True
                    break
                good = np.flatnonzero(~bad)
                v[bad] = np.interp(np.flatnonzero(bad), good, v[good])
                notes.append(f"{key}: {int(bad.sum())} missing sample(s) filled linearly")
            cols[key] = v
        if skip:
            continue
        heel = np.stack([cols["RHEE.PosX"], cols["RHEE.PosY"]], axis=1)
        meta = np.stack([cols["RMT5.PosX"], cols["RMT5.PosY"]], axis=1)
        ankle = foot_fixed_point(heel, meta, ankle_local)
        rec = FootRecording(
            name=f"csu_treadmill_right_{k}", body_mass_kg=67.2, side="right",
            source="shared/data/csu-hmc-leg2d-treadmill-walk (CSU HMC GaitAnalysisToolKit rawdata.txt)",
            time_s=t[sl], ankle_x_m=ankle[:, 0], ankle_y_m=ankle[:, 1],
            foot_angle_rad=_foot_angle(heel[:, 0], heel[:, 1], meta[:, 0], meta[:, 1]),
            grf_x_N=col["FP2.ForX"][sl], grf_y_N=fy[sl],
            cop_x_m=_cop_where_loaded(col["FP2.MomZ"][sl] / fy[sl], fy[sl], threshold_n),
            extra={"ankle_marker_x_m": cols["RLM.PosX"], "ankle_marker_y_m": cols["RLM.PosY"]},
            notes=notes + [f"belt velocity {belt:.3f} m/s, estimated: median RMT5 x velocity in mid-stance",
                           "ankle: foot-fixed at the RLM marker's mean position in the RHEE-RMT5 frame"],
            ground_velocity_x_m_s=belt)
        rec.validate()
        out.append(rec)
    return out


class _Columns(dict):
    """Columns by name; a missing one is a RecordingError naming the file, not a KeyError."""

    def __init__(self, where, items):
        super().__init__(items)
        self.where = where

    def __missing__(self, name):
        raise RecordingError(f"{self.where}: missing column {name!r}")


def _loadtxt(path: Path, lines: list[str], **kw) -> np.ndarray:
    """np.loadtxt of a file's lines, its complaints (a row short of values, a word for a number)
    raised as RecordingError naming the file."""
    try:
        return np.loadtxt(lines, ndmin=2, **kw)
    except ValueError as exc:
        raise RecordingError(f"{path}: {exc}") from None


def _named_columns(path: Path, names: list[str], table: np.ndarray) -> _Columns:
    if table.shape[0] == 0 or table.shape[1] != len(names):
        raise RecordingError(f"{path}: {table.shape[0]} rows of {table.shape[1]} numbers; the header names "
                             f"{len(names)} columns")
    if len(set(names)) != len(names):
        raise RecordingError(f"{path}: column(s) {sorted({n for n in names if names.count(n) > 1})} appear more than once")
    return _Columns(path, {n: table[:, i] for i, n in enumerate(names)})


def read_trc(path: Path) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """An OpenSim .trc marker file: (time, {marker: (n, 3) in metres}), from mm or m as its header says."""
    lines = read_text(path, what="a marker file (.trc)").splitlines()
    fields = lines[2].split() if len(lines) > 5 else []
    if len(fields) < 5:
        raise RecordingError(f"{path}, line 3: expected the .trc header (DataRate ... Units ...) and data from line 6")
    units = fields[4]
    scale = {"mm": 1e-3, "m": 1.0, "cm": 1e-2}.get(units)
    if scale is None:
        raise RecordingError(f"{path}: unknown marker units {units!r}")
    names = [n.strip() for n in lines[3].split("\t")[2:] if n.strip()]
    try:
        data = np.genfromtxt(lines[5:], delimiter="\t", ndmin=2)
    except ValueError as exc:
        raise RecordingError(f"{path}: {exc}") from None
    if data.shape[0] == 0 or data.shape[1] < 2 + 3 * len(names):
        raise RecordingError(f"{path}: {data.shape[1]} columns of numbers; {len(names)} markers need {2 + 3 * len(names)}")
    return data[:, 1], _Columns(path, {n: data[:, 2 + 3 * i: 5 + 3 * i] * scale for i, n in enumerate(names)})


def read_mot(path: Path) -> dict[str, np.ndarray]:
    """An OpenSim .mot/.sto table: {column: values}; the header ends at 'endheader'."""
    lines = read_text(path, what="an OpenSim table (.mot)").splitlines()
    end = next((i for i, line in enumerate(lines) if line.strip() == "endheader"), None)
    if end is None or end + 1 >= len(lines):
        raise RecordingError(f"{path}: no 'endheader' line followed by the column names")
    names = [n.strip() for n in lines[end + 1].split("\t")]
    return _named_columns(path, names, _loadtxt(path, lines[end + 2:]))


def load_rajagopal_walk(root: Path | None = None, threshold_n: float = 20.0,
                        margin_s: float = SWING_MARGIN_S) -> list[FootRecording]:
    """Rajagopal et al. (2016) overground walk: every complete stance of either foot, with margin_s
    of swing either side (within the file). Markers at
    100 Hz (R/L.Ankle = ankle; foot angle from R/L.Heel to R/L.MT5; OpenSim axes, x forward, y up);
    plate forces and COP at 2000 Hz, averaged over 10 ms and sampled at the marker times. The body
    mass is not documented: it is estimated from the first right stance as 2 * integral(Fy dt) /
    (g * stride time), since each foot carries half the weight over a stride."""
    folder = (root or data_dir()) / "opensim-rajagopal-walk-run"
    t, markers = read_trc(folder / "motion_capture_walk.trc")
    grf = read_mot(folder / "grf_walk.mot")
    tg = grf["time"]
    window = max(1, int(round(0.01 / np.median(np.diff(tg)))))
    smooth = lambda v: np.convolve(v, np.ones(window) / window, mode="same")
    mass = _mass_from_impulse(tg, grf["ground_force_r_vy"], threshold_n, str(folder))
    out = []
    for side, prefix in (("right", "R"), ("left", "L")):
        key = "r" if side == "right" else "l"
        marker, heel_all, mt5_all = (markers[f"{prefix}.{m}"][:, :2] for m in ("Ankle", "Heel", "MT5"))
        ankle_local = foot_local(marker, heel_all, mt5_all)
        for k, (on, off) in enumerate(_stances(grf[f"ground_force_{key}_vy"], threshold_n), start=1):
            a, b = tg[on], tg[off - 1]
            sel = (t >= a - margin_s) & (t <= b + margin_s)
            ts = t[sel]
            heel, mt5 = heel_all[sel], mt5_all[sel]
            ankle = foot_fixed_point(heel, mt5, ankle_local)
            sample = lambda name, at=ts: np.interp(at, tg, smooth(grf[name]))  # noqa: E731
            rec = FootRecording(
                name=f"rajagopal_walk_{side}_{k}", body_mass_kg=round(float(mass), 1), side=side,
                source="shared/data/opensim-rajagopal-walk-run (Rajagopal et al. 2016; motion_capture_walk.trc, grf_walk.mot)",
                time_s=ts, ankle_x_m=ankle[:, 0], ankle_y_m=ankle[:, 1],
                foot_angle_rad=_foot_angle(heel[:, 0], heel[:, 1], mt5[:, 0], mt5[:, 1]),
                grf_x_N=sample(f"ground_force_{key}_vx"), grf_y_N=sample(f"ground_force_{key}_vy"),
                cop_x_m=_cop_where_loaded(sample(f"ground_force_{key}_px"), sample(f"ground_force_{key}_vy"), threshold_n),
                extra={"ankle_marker_x_m": marker[sel, 0], "ankle_marker_y_m": marker[sel, 1]},
                notes=[f"stance {k}: Fy > {threshold_n:g} N from t = {a:.3f} to {b:.3f} s",
                       f"body mass {mass:.1f} kg estimated from the right vertical impulse (not documented)",
                       f"ankle: foot-fixed at the {prefix}.Ankle marker's mean position in the {prefix}.Heel-{prefix}.MT5 frame"])
            rec.validate()
            out.append(rec)
    return out


def _mass_from_impulse(t: np.ndarray, fy: np.ndarray, threshold_n: float, where: str) -> float:
    """Body mass (kg) from one foot's first complete stance: 2 * integral(Fy dt) / (g * stride time),
    since each foot carries half the weight over a stride (for recordings that do not give it)."""
    from scipy.integrate import trapezoid

    loaded = fy > threshold_n
    onsets = np.flatnonzero(loaded[1:] & ~loaded[:-1]) + 1
    complete = _stances(fy, threshold_n)
    if not complete or not np.any(onsets > complete[0][0]):
        raise RecordingError(f"{where}: no complete stance followed by another foot strike; cannot estimate the body mass")
    on, off = complete[0]
    stride = t[onsets[onsets > on][0]] - t[on]
    return float(2 * trapezoid(fy[on:off], t[on:off]) / (9.81 * stride))


def load_gait2354_walk(root: Path | None = None, threshold_n: float = 20.0,
                       margin_s: float = SWING_MARGIN_S) -> list[FootRecording]:
    """OpenSim's subject01 walk (gait2354 example; treadmill, inferred): every complete stance of
    either foot, with margin_s of swing either side (within the file). Markers at 60 Hz, plates at 600 Hz averaged over 10 ms at the marker times; the
    files' time columns are rounded to 1 ms, so times are rebuilt from the rates.
    There is no malleolus marker: the ankle is the functional joint centre (SCoRE) of the shank
    cluster (Shank.Upper/Front/Rear) and the foot cluster (Heel, Midfoot.Sup/Lat, Toe.Tip/Lat/Med),
    in the sagittal plane, as a point fixed in the foot. Foot angle: Heel to the mid-point of
    Toe.Lat and Toe.Med (the metatarsal heads). Body mass from the right vertical impulse (not
    documented). The belt velocity is estimated as in the CSU loader, from the Toe.Lat-Toe.Med mid-point."""
    folder = (root or data_dir()) / "opensim-gait2354-subject01-walk"
    _, markers = read_trc(folder / "subject01_walk1.trc")
    n_frames = len(next(iter(markers.values())))
    t = np.arange(n_frames) / 60.0
    grf = read_mot(folder / "subject01_walk1_grf.mot")
    tg = np.arange(len(grf["time"])) / 600.0
    window = 6
    smooth = lambda v: np.convolve(v, np.ones(window) / window, mode="same")  # noqa: E731
    mass = _mass_from_impulse(tg, grf["ground_force_vy"], threshold_n, str(folder))
    out = []
    for side, prefix, key in (("right", "R", ""), ("left", "L", "1_")):
        shank, foot = (np.stack([markers[f"{prefix}.{m}"][:, :2] for m in names], axis=1)  # sagittal x, y
                       for names in (("Shank.Upper", "Shank.Front", "Shank.Rear"),
                                     ("Heel", "Midfoot.Sup", "Midfoot.Lat", "Toe.Tip", "Toe.Lat", "Toe.Med")))
        ankle_all, residual = functional_joint_centre(shank, foot)
        heel_all = markers[f"{prefix}.Heel"][:, :2]
        meta_all = (markers[f"{prefix}.Toe.Lat"][:, :2] + markers[f"{prefix}.Toe.Med"][:, :2]) / 2
        stances = _stances(grf[f"{key}ground_force_vy"], threshold_n)
        cores = [(t >= tg[a]) & (t <= tg[b - 1]) for a, b in stances]
        mids = [np.gradient(meta_all[s, 0], t[s])[s.sum() // 3: 2 * s.sum() // 3] for s in cores]  # as CSU's
        sels = [(t >= tg[a] - margin_s) & (t <= tg[b - 1] + margin_s) for a, b in stances]
        belt = float(np.nanmedian(np.concatenate(mids))) if mids else 0.0
        for k, ((on, off), sel) in enumerate(zip(stances, sels), start=1):
            ts = t[sel]
            ankle, heel, meta = ankle_all[sel], heel_all[sel], meta_all[sel]
            sample = lambda name, at=ts: np.interp(at, tg, smooth(grf[name]))  # noqa: E731
            rec = FootRecording(
                name=f"gait2354_walk_{side}_{k}", body_mass_kg=round(mass, 1), side=side,
                source="shared/data/opensim-gait2354-subject01-walk (OpenSim example; subject01_walk1.trc, _grf.mot)",
                time_s=ts, ankle_x_m=ankle[:, 0], ankle_y_m=ankle[:, 1],
                foot_angle_rad=_foot_angle(heel[:, 0], heel[:, 1], meta[:, 0], meta[:, 1]),
                grf_x_N=sample(f"{key}ground_force_vx"), grf_y_N=sample(f"{key}ground_force_vy"),
                cop_x_m=_cop_where_loaded(sample(f"{key}ground_force_px"), sample(f"{key}ground_force_vy"), threshold_n),
                notes=[f"stance {k}: Fy > {threshold_n:g} N from t = {tg[on]:.3f} to {tg[off - 1]:.3f} s",
                       f"body mass {mass:.1f} kg estimated from the right vertical impulse (not documented)",
                       f"ankle: functional joint centre of shank and foot clusters (SCoRE), residual {1e3 * residual:.1f} mm",
                       f"belt velocity {belt:.3f} m/s, estimated: median x velocity of the toe markers' "
                       "mid-point in mid-stance"],
                ground_velocity_x_m_s=belt)
            rec.validate()
            out.append(rec)
    return out


LOADERS = {"winter-appendix-a": load_winter_appendix_a, "csu-hmc-leg2d-treadmill-walk": load_csu_treadmill,
           "opensim-gait2354-subject01-walk": load_gait2354_walk, "opensim-rajagopal-walk-run": load_rajagopal_walk}


def load_all(root: Path | None = None) -> dict[str, list[FootRecording]]:
    """Every loader's stances, by data folder (each folder is one subject)."""
    out = {folder: loader(root) for folder, loader in LOADERS.items()}
    for folder, stances in out.items():
        for rec in stances:
            rec.subject = rec.subject or folder
    return out


def export_all(out_dir: str | Path, root: Path | None = None) -> list[Path]:
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    return [rec.write(out / f"{rec.name}.csv") for recs in load_all(root).values() for rec in recs]
