"""Optimizers behind one ask/tell interface, in the search space's dimensionless z (space.py).

`ask()` returns the points (a list of z vectors) whose objectives the optimizer needs next, all of
which may be evaluated in parallel; `tell(values)` gives them back in the same order. An optimizer
holds its whole state in plain attributes, so a pickle of it is its checkpoint; the same start and
seed give the same sequence of points whichever executor evaluates them.

- `OriginalPattern`: the seed's pattern search as it describes it. From the current point, try
  +delta and -delta on every parameter (2n walks, in one parallel batch); take each parameter's
  individual improvement (the better of its two trials, where it beats the current point) and apply
  them all together; accept the combined point if it is better than the current one; if nothing
  improved or the combination is not better, halve delta; stop when delta falls below `tolerance`.
- `GreedyPattern`: the seed's greedy variant. For each parameter in turn, try +delta, and -delta if
  that did not improve; accept an improvement at once and keep pushing the same move while it
  improves; after a sweep over all parameters with no improvement, halve delta; stop below
  `tolerance`. The two trials of a parameter are asked together, and a push asks the next two
  moves together (x + delta, x + 2 delta): the decisions are those of the one-at-a-time search,
  and the batches of two keep two cores busy; the trials that the serial search would not have
  made are counted, as every evaluation is.
- `CMAES`: Hansen's `cma` package (CMA-ES), from the start with step size `sigma` (in scales), its
  population asked and told as one batch.

Every search walks its start first (evaluation 0), so that each reports its reduction from the same
point.

Bounds: every point is clipped into the space's box before it is asked.
"""
from __future__ import annotations

import numpy as np

# The first steps, in scales (0.02 rad for a coefficient of the default space), measured on the
# default space from the committed gait: the greedy search at 1 scale failed 15 % of 700 walks
# (most too slow), at 0.5 scale 1 %. CMA-ES at sigma 0.5 failed 21 % of 1500; over seeds 1-3 of
# 700 walks, at sigma 0.3 10-14 % failed (best 5.92-6.55 J/(kg m)), at 0.25 5-10 % (5.96-6.28),
# at 0.15 6-8 % (5.83-6.46). The smaller steps explore gaits that walk, which is what the search
# is for. (The committed search results were found at sigma 0.3: their commands say so.)
DELTA = 0.5
SIGMA = 0.25


class Optimizer:
    name = ""

    def ask(self) -> list[np.ndarray]:
        raise NotImplementedError

    def tell(self, values) -> None:
        raise NotImplementedError

    @property
    def done(self) -> bool:
        raise NotImplementedError

    def status(self) -> str:
        return ""


class _Pattern(Optimizer):
    def __init__(self, z0, lower, upper, delta: float = DELTA, tolerance: float = 1 / 16):
        self.z = np.clip(np.asarray(z0, float), lower, upper)
        self.lower, self.upper = np.asarray(lower, float), np.asarray(upper, float)
        self.delta, self.tolerance = float(delta), float(tolerance)
        self.f = None          # the current point's objective (None: not yet evaluated)
        self.pending = None    # what the asked points are for
        self.accepted = 0      # moves accepted

    def _move(self, i: int, step: float, z=None) -> np.ndarray:
        """The point z (default: the current one) moved by step along parameter i, kept in bounds."""
        z = (self.z if z is None else z).copy()
        z[i] = np.clip(z[i] + step, self.lower[i], self.upper[i])
        return z

    @property
    def done(self) -> bool:
        return self.delta < self.tolerance

    def status(self) -> str:
        return f"delta {self.delta:g} scales, {self.accepted} moves accepted"


class OriginalPattern(_Pattern):
    name = "pattern"

    def ask(self):
        if self.f is None:
            self.pending = ("start",)
            return [self.z.copy()]
        if self.pending and self.pending[0] == "combined":
            return [self.pending[1].copy()]
        n = len(self.z)
        self.pending = ("probe",)
        return [self._move(i, s * self.delta) for i in range(n) for s in (1.0, -1.0)]

    def tell(self, values):
        values = [float(v) for v in values]
        kind = self.pending[0]
        if kind == "start":
            self.f, self.pending = values[0], None
        elif kind == "probe":
            combined, any_better = self.z.copy(), False
            for i in range(len(self.z)):
                fp, fm = values[2 * i], values[2 * i + 1]
                if min(fp, fm) < self.f:
                    combined[i] = self._move(i, self.delta if fp <= fm else -self.delta)[i]
                    any_better = True
            if any_better:
                self.pending = ("combined", combined)
            else:
                self.delta /= 2
                self.pending = None
        else:  # the combined move
            if values[0] < self.f:
                self.z, self.f = self.pending[1], values[0]
                self.accepted += 1
            else:
                self.delta /= 2
            self.pending = None


class GreedyPattern(_Pattern):
    name = "greedy"

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.i = 0                 # the parameter being tried
        self.improved_in_sweep = False
        self.push = 0.0            # the step being pushed (0: trying a new parameter)

    def ask(self):
        if self.f is None:
            self.pending = ("start",)
            return [self.z.copy()]
        if self.push:
            first = self._move(self.i, self.push)
            second = self._move(self.i, self.push, first)
            self.pending = ("push", first, second)
            return [first, second]
        self.pending = ("trial", self._move(self.i, self.delta), self._move(self.i, -self.delta))
        return [self.pending[1], self.pending[2]]

    def _next_parameter(self):
        self.push = 0.0
        self.i += 1
        if self.i == len(self.z):
            self.i = 0
            if not self.improved_in_sweep:
                self.delta /= 2
            self.improved_in_sweep = False

    def _accept(self, z, f):
        self.z, self.f = z, f
        self.accepted += 1
        self.improved_in_sweep = True

    def tell(self, values):
        values = [float(v) for v in values]
        kind = self.pending[0]
        if kind == "start":
            self.f = values[0]
        elif kind == "trial":
            fp, fm = values
            if fp < self.f:  # a move clipped to the bound is the current point: never better
                self._accept(self.pending[1], fp)
                self.push = self.delta
            elif fm < self.f:
                self._accept(self.pending[2], fm)
                self.push = -self.delta
            else:
                self._next_parameter()
        else:  # a push: accept the first move, then the second, while each improves
            f1, f2 = values
            if f1 < self.f:
                self._accept(self.pending[1], f1)
                if f2 < self.f:
                    self._accept(self.pending[2], f2)
                else:
                    self._next_parameter()
            else:
                self._next_parameter()
        self.pending = None


class CMAES(Optimizer):
    name = "cma"

    def __init__(self, z0, lower, upper, sigma: float = SIGMA, seed: int = 1, popsize: int | None = None):
        import cma

        opts = {"bounds": [list(lower), list(upper)], "seed": int(seed) + 1,  # cma's seed 0 means "random"
                "verbose": -9, "tolfun": 1e-6}
        if popsize:
            opts["popsize"] = int(popsize)
        self.es = cma.CMAEvolutionStrategy(np.clip(np.asarray(z0, float), lower, upper).tolist(), float(sigma), opts)
        self.lower, self.upper = np.asarray(lower, float), np.asarray(upper, float)
        self.z0 = np.clip(np.asarray(z0, float), self.lower, self.upper)
        self.start_f = None   # the start's own objective: walked first, as the pattern searches walk it
        self.asked = None

    def ask(self):
        if self.start_f is None:
            return [self.z0.copy()]
        self.asked = self.es.ask()
        return [np.clip(np.asarray(z, float), self.lower, self.upper) for z in self.asked]

    def tell(self, values):
        if self.start_f is None:  # the start is reported against, not told: CMA-ES samples around it
            self.start_f = float(values[0])
            return
        self.es.tell(self.asked, [float(v) for v in values])
        self.asked = None

    @property
    def done(self) -> bool:
        return bool(self.es.stop())

    def status(self) -> str:
        return f"generation {self.es.countiter}, sigma {self.es.sigma:.3g} scales"


METHODS = {"pattern": OriginalPattern, "greedy": GreedyPattern, "cma": CMAES}


def make(method: str, z0, lower, upper, seed: int = 1, **options) -> Optimizer:
    if method not in METHODS:
        raise ValueError(f"method must be one of {', '.join(METHODS)}, got {method!r}")
    if method == "cma":
        return CMAES(z0, lower, upper, seed=seed, **options)
    return METHODS[method](z0, lower, upper, **options)
