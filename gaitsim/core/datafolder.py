"""Where the recordings live, and the error every reader of them raises.

The recordings stay outside the project (shared/DESIGN.md section 6): one setting, $GAITSIM_DATA,
defaulting to ../shared/data beside the checkout. Walking (Winter's angles for the trajectories and
the figures) and the foot (every stance) both read from here, so the locator belongs to neither.
"""
from __future__ import annotations

import os
from pathlib import Path


class RecordingError(ValueError):
    """A recording is malformed; the message names the file, the column and the problem."""


def data_dir() -> Path:
    """The shared recordings folder: $GAITSIM_DATA, else ../shared/data beside the project."""
    env = os.environ.get("GAITSIM_DATA")
    if env:
        return Path(env)
    # gaitsim/core/datafolder.py -> the checkout's parent folder holds shared/
    return Path(__file__).resolve().parents[3] / "shared" / "data"
