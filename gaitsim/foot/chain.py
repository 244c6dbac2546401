"""The measurement chain of a gait lab, as a model that a fit can apply to its own predictions.

A lab samples markers at its camera rate, low-passes them with a zero-lag Butterworth filter
(filtfilt: the order doubles and the gain squares) and resamples them to the recording's time
base; it samples the plate at a higher rate and low-passes it too. A recording compared with an
unfiltered model therefore looks wrong where the filter removed real content (heel strike,
push-off): 1-3 mm and about a degree at 6-10 Hz, more than the marker noise. The fit applies the
same (linear) chain to its model signals and compares like with like.

A recording states its chain in optional header lines (all or none):

    # marker_rate_hz: 150
    # marker_filter_hz: 7.5       (zero-lag Butterworth, order 2 per pass unless marker_filter_order)
    # plate_rate_hz: 1000
    # plate_filter_hz: 40
    # marker_noise_m: 0.0008      (per coordinate, before filtering; optional)

Without them the chain is unknown and the fit compares unfiltered model signals (a white prior).
"""
from __future__ import annotations

import functools
from dataclasses import asdict, dataclass

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.signal import butter, filtfilt

from .. import _sim
from ..core.datafolder import parse_float
from .recording import FootRecording, RecordingError


@functools.lru_cache(maxsize=64)
def _butter(order: int, wn: float):
    """Butterworth coefficients, designed once per (order, cutoff): the fits filter thousands of times."""
    return butter(order, wn)

HEADER_KEYS = {"marker_rate_hz": "marker_rate_hz", "marker_filter_hz": "marker_cutoff_hz",
               "marker_filter_order": "marker_order", "plate_rate_hz": "plate_rate_hz",
               "plate_filter_hz": "force_cutoff_hz", "plate_filter_order": "force_order"}
# Every header that describes the lab rather than the stance: the chain, the marker noise, and the
# point the plate's moment is taken about (read by gaitsim.foot.eiv.StanceData).
LAB_HEADERS = (*HEADER_KEYS, "marker_noise_m", "plate_origin_x_m")


@dataclass
class MeasurementChain:
    marker_rate_hz: float = 100.0
    marker_cutoff_hz: float = 6.0
    marker_order: int = 2  # per pass
    plate_rate_hz: float = 1000.0
    force_cutoff_hz: float = 40.0
    force_order: int = 2

    def __post_init__(self):
        for name in ("marker_rate_hz", "plate_rate_hz", "marker_cutoff_hz", "force_cutoff_hz"):
            setattr(self, name, _sim.real_number(f"measurement chain: {name}", getattr(self, name)))
        for name in ("marker_order", "force_order"):  # butter() of order 0 fails deep in scipy; high orders ring
            setattr(self, name, _sim.count(f"measurement chain: {name}", getattr(self, name), minimum=1, maximum=8))
        for name in ("marker_rate_hz", "plate_rate_hz"):
            if not (np.isfinite(getattr(self, name)) and getattr(self, name) > 0):
                raise ValueError(f"measurement chain: {name} must be a positive number, got {getattr(self, name)}")
        for cut, rate in (("marker_cutoff_hz", "marker_rate_hz"), ("force_cutoff_hz", "plate_rate_hz")):
            c, r = getattr(self, cut), getattr(self, rate)
            if not (np.isfinite(c) and 0 < c < r / 2):
                raise ValueError(f"measurement chain: {cut} = {c} must lie between 0 and half of {rate} ({r / 2:g})")

    def as_dict(self) -> dict:
        return asdict(self)

    def header(self) -> dict[str, str]:
        """The chain as recording header entries (FootRecording.meta) that from_recording reads back."""
        inv = {v: k for k, v in HEADER_KEYS.items()}
        return {inv[k]: f"{v:g}" for k, v in asdict(self).items()}

    @classmethod
    def from_recording(cls, rec: FootRecording) -> "MeasurementChain | None":
        """The chain the recording's header states, None if it states none; a partial or malformed
        statement is an error naming the file and the header."""
        given = {k: rec.meta[k] for k in HEADER_KEYS if k in rec.meta}
        if not given:
            return None
        missing = [k for k in ("marker_rate_hz", "marker_filter_hz", "plate_rate_hz", "plate_filter_hz") if k not in given]
        if missing:
            raise RecordingError(f"{rec.name}: the measurement chain is stated only in part: header(s) "
                                 f"{', '.join(missing)} missing")
        values = {}
        for key, text in given.items():
            try:
                number = parse_float(text)  # refuses 1_0 before int() would read it as 10
                values[HEADER_KEYS[key]] = int(text) if key.endswith("order") else number
            except ValueError:
                raise RecordingError(f"{rec.name}: header '{key}' must be a number, got {text!r}") from None
        try:
            return cls(**values)
        except ValueError as exc:
            raise RecordingError(f"{rec.name}: {exc}") from None

    def _ba(self, cutoff: float, rate: float, order: int):
        return _butter(order, cutoff / (rate / 2.0))

    def filter_markers(self, x: np.ndarray, axis: int = 0) -> np.ndarray:
        """Zero-lag low-pass of samples taken at the marker rate."""
        b, a = self._ba(self.marker_cutoff_hz, self.marker_rate_hz, self.marker_order)
        return filtfilt(b, a, x, axis=axis, padtype="odd")

    def filter_forces(self, f: np.ndarray, axis: int = 0) -> np.ndarray:
        """Zero-lag low-pass of samples taken at the plate rate."""
        b, a = self._ba(self.force_cutoff_hz, self.plate_rate_hz, self.force_order)
        return filtfilt(b, a, f, axis=axis, padtype="odd")

    def markers_to_record(self, t_marker: np.ndarray, x: np.ndarray, t_record: np.ndarray) -> np.ndarray:
        """Marker samples (rows at t_marker) filtered and resampled by cubic interpolation onto the
        recording's times. Linear in x, so a basis matrix can be pushed through once."""
        return CubicSpline(t_marker, self.filter_markers(x), axis=0)(t_record)

    def filtered_noise_std(self, sigma: float, which: str = "marker", n: int = 20000, seed: int = 0) -> float:
        """Standard deviation of white noise of std sigma (at the marker or plate rate) after the
        zero-lag filter, by pushing a fixed sample of it through."""
        cutoff, rate, order = ((self.marker_cutoff_hz, self.marker_rate_hz, self.marker_order) if which == "marker"
                               else (self.force_cutoff_hz, self.plate_rate_hz, self.force_order))
        b, a = self._ba(cutoff, rate, order)
        w = np.random.default_rng(seed).normal(0.0, sigma, n)
        return float(filtfilt(b, a, w)[n // 10: -n // 10].std())
