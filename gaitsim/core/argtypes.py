"""Range-checked numbers for the command line: argparse refuses a bad value with the argument's name
and the range (`gaitsim walk: error: argument --steps: ...`) before any work starts, instead of a
traceback, a silent backwards integration or a MemoryError an hour later.

The ranges are what the commands can do, not what a user should want: wide, but finite."""
from __future__ import annotations

import argparse
import math


def path_arg(text: str) -> str:
    """A file or folder name: not empty (an empty --out would mean "the default" and overwrite it)."""
    if not text.strip() or "\0" in text:
        raise argparse.ArgumentTypeError(f"{text!r} is not a path")
    return text


def _digits(text: str) -> str:
    """Python reads 1_0 as 10: on a command line that is a typo, not a number."""
    if "_" in text:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number")
    return text


def integer(lo: int, hi: int):
    """An int in [lo, hi]."""
    def parse(text: str) -> int:
        try:
            value = int(_digits(text))
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
        if not lo <= value <= hi:
            raise argparse.ArgumentTypeError(f"{value} is outside {lo}..{hi}")
        return value
    parse.__name__ = "integer"  # argparse names the type in some messages
    return parse


def number(lo: float, hi: float, open_low: bool = False):
    """A finite float in [lo, hi] (or (lo, hi] with open_low)."""
    def parse(text: str) -> float:
        try:
            value = float(_digits(text))
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
        if not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"{text} is not a finite number")
        if value < lo or value > hi or (open_low and value == lo):
            raise argparse.ArgumentTypeError(f"{value:g} is outside {'(' if open_low else '['}{lo:g}, {hi:g}]")
        return value
    parse.__name__ = "number"
    return parse
