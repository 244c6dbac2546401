"""The mismatch diagnosis: where a foot model misses its recordings, which physics (or which
measurement error) it left out, added from a catalog, and kept only when the fit improves on data
it did not see (decide.py says how)."""
from .catalog import CATALOG, Entry, list_catalog
from .decide import Candidate, Diagnosis, diagnose
from .locate import PHASES, REGIONS, locate

__all__ = ["CATALOG", "PHASES", "REGIONS", "Candidate", "Diagnosis", "Entry", "diagnose", "list_catalog", "locate"]
