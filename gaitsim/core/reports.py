"""Reports as plain JSON: every command that prints or writes JSON passes its result through here."""
from __future__ import annotations

import numpy as np


def write_report(path, value, echo: bool, wrote: str) -> None:
    """A command's JSON report written to `path`; printed whole when `echo` (--json: stdout holds the
    JSON only), else the one line `wrote`."""
    import json

    text = json.dumps(plain(value), indent=2)
    path.write_text(text)
    print(text if echo else wrote)


def plain(value):
    """numpy numbers and arrays as JSON numbers and lists, NaN and infinities as null (JSON has no
    NaN: a bare NaN token breaks every strict reader)."""
    if isinstance(value, dict):
        return {str(k): plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [plain(v) for v in value]
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value) if np.isfinite(value) else None
    return value
