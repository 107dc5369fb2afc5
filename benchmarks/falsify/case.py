"""Case records: one falsifier episode, replayable, and what it measured.

A :class:`Case` holds everything an episode depends on (barrier name, start state,
current, obstacles, policy family and its physical parameters, horizon, decision period,
seed, degradation), in SI units and radians; :class:`Outcome` holds what it measured. Both
convert to and from plain JSON dicts; floats round-trip exactly (``json`` writes ``repr``), so a
replayed case reproduces its figures bit for bit.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import MISSING, asdict, dataclass, fields
from typing import Any

from benchmarks.falsify.degrade import check_degradation
from benchmarks.falsify.errors import FalsifyError
from benchmarks.falsify.policies import family

__all__ = ["Case", "Outcome"]


def _floats(name: str, value: object, n: int) -> tuple[float, ...]:
    try:
        t = tuple(float(x) for x in value)  # type: ignore[union-attr]
    except (TypeError, ValueError):
        raise FalsifyError(f"case {name} must be {n} numbers, got {value!r}") from None
    if len(t) != n or not all(math.isfinite(x) for x in t):
        raise FalsifyError(f"case {name} must be {n} finite numbers, got {value!r}")
    return t


@dataclass(frozen=True)
class Case:
    """One episode's set-up (see the module docstring)."""

    barrier: str
    family: str
    params: tuple[float, ...]
    eta: tuple[float, float, float]  # x_N m, y_E m, psi rad
    nu: tuple[float, float, float]  # u m/s, v m/s, r rad/s
    mu: tuple[float, float]  # N, actual forces
    alpha: tuple[float, float]  # rad, actual azimuths
    U_c: float  # m/s
    beta_c: float  # rad, direction the current flows towards
    obstacles: tuple[tuple[float, float, float], ...]  # (x m, y m, r m)
    horizon: float  # s
    decision_period: float = 0.1  # s, the nominal policy's decision interval
    seed: int = 0
    kind: str = "given"  # "adversarial", "monte_carlo" or "given"
    degrade: str = "none"  # benchmarks.falsify.degrade.DEGRADATIONS
    U_c_hat: float | None = None  # m/s, the shield's current bound (None: its default)

    def __post_init__(self) -> None:
        if not isinstance(self.barrier, str) or not self.barrier:
            raise FalsifyError(f"case barrier must be a non-empty name, got {self.barrier!r}")
        fam = family(self.family)
        object.__setattr__(self, "params", _floats("params", self.params, fam.n_params()))
        for name, n in (("eta", 3), ("nu", 3), ("mu", 2), ("alpha", 2)):
            object.__setattr__(self, name, _floats(name, getattr(self, name), n))
        obs = self.obstacles
        if isinstance(obs, (str, bytes)) or not hasattr(obs, "__iter__"):
            raise FalsifyError(f"case obstacles must be (x, y, r) rows, got {obs!r}")
        rows = tuple(_floats("obstacle", o, 3) for o in obs)
        if not rows or any(o[2] <= 0.0 for o in rows):
            raise FalsifyError(f"case needs obstacles with radius > 0 m, got {obs!r}")
        object.__setattr__(self, "obstacles", rows)
        for name in ("U_c", "beta_c", "horizon", "decision_period"):
            (v,) = _floats(name, [getattr(self, name)], 1)
            object.__setattr__(self, name, v)
        if self.U_c < 0.0:
            raise FalsifyError(f"case U_c must be >= 0 m/s, got {self.U_c}")
        if self.horizon <= 0.0 or self.decision_period <= 0.0:
            raise FalsifyError(
                f"case horizon and decision_period must be > 0 s, got {self.horizon}, "
                f"{self.decision_period}"
            )
        if isinstance(self.seed, bool) or not isinstance(self.seed, int):
            raise FalsifyError(f"case seed must be an integer, got {self.seed!r}")
        check_degradation(self.degrade)
        if self.U_c_hat is not None:
            (v,) = _floats("U_c_hat", [self.U_c_hat], 1)
            if v <= 0.0:
                raise FalsifyError(f"case U_c_hat must be > 0 m/s or None, got {v}")
            object.__setattr__(self, "U_c_hat", v)

    @property
    def V_c(self) -> tuple[float, float]:
        """Current velocity in NED (m/s)."""
        return (self.U_c * math.cos(self.beta_c), self.U_c * math.sin(self.beta_c))

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["V_c"] = list(self.V_c)  # informative; U_c and beta_c are what the env takes
        return d

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Case:
        if not isinstance(d, Mapping):
            raise FalsifyError(f"a case must be a JSON object, got {d!r}")
        names = {f.name for f in fields(cls)}
        missing = {f.name for f in fields(cls) if f.default is MISSING} - set(d)
        if missing:
            raise FalsifyError(f"case record lacks {sorted(missing)}")
        return cls(**{k: v for k, v in d.items() if k in names})


@dataclass(frozen=True)
class Outcome:
    """What one episode measured: the distance named by ``distance`` ("point": d (57) of
    the reference point; "hull": the hull disc's clearance) and the margin named by
    ``margin`` ("h": the shield's smallest h per sample; "S_V": the invariant shield's
    margin of S_{V_c} at its decision states, h0 the margin of S at the start), see
    :data:`benchmarks.falsify.episode.MEASURES`."""

    min_d: float  # m, min over the episode of the distance to the nearest obstacle
    t_min_d: float  # s, when min_d occurred
    min_h: float  # m, min over the run of the margin
    d0: float  # m, distance at the start
    h0: float  # m, the margin at the start
    steps: int  # physics samples run
    termination: str | None  # the env's reason if it ended the episode early
    #: m, min d after the first :data:`~benchmarks.falsify.episode.T_SKIP` s (or half the
    #: horizon, if shorter)
    min_d_late: float = math.inf
    distance: str = "point"
    margin: str = "h"
    min_point_d: float = math.nan  # m, min over the episode of d (57) of the reference point

    @property
    def collided(self) -> bool:
        return self.min_d < 0.0

    @property
    def objective(self) -> float:
        """The search's objective (m): min d if the episode collided, else min d after the
        first seconds (:attr:`min_d_late`)."""
        return self.min_d if self.min_d < 0.0 else self.min_d_late

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["collided"] = self.collided
        if not math.isfinite(self.min_d_late):
            d["min_d_late"] = None  # plain JSON has no infinity
        if not math.isfinite(self.min_point_d):
            d["min_point_d"] = None
        for k in ("min_h", "h0"):  # a margin of S is -inf where the backup misses T
            if not math.isfinite(d[k]):
                d[k] = None
        return d

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Outcome:
        if isinstance(d, Mapping):
            nones = {"min_d_late": math.inf, "min_point_d": math.nan, "min_h": -math.inf,
                     "h0": -math.inf}  # fmt: skip
            d = {**d, **{k: v for k, v in nones.items() if k in d and d[k] is None}}
        try:
            return cls(**{f.name: d[f.name] for f in fields(cls) if f.name in d or
                          f.default is MISSING})  # fmt: skip
        except (KeyError, TypeError) as exc:
            raise FalsifyError(f"bad outcome record {d!r}: {exc}") from None
