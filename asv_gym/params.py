"""Vessel and thruster parameters of the milliAmpere ferry (frozen dataclasses, SI units).

Sources are given per preset; see ``docs/model.md`` and the paper's Table I.
The dataclasses validate themselves at construction and offer the packed float64 arrays that
the compiled model kernels take (:meth:`VesselParams.arrays`, :meth:`ThrusterParams.array`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from functools import cached_property

import numpy as np

from asv_gym.errors import ConfigError
from asv_gym.validate import real_number

__all__ = [
    "ALPHA_RATE", "DEADBAND", "L_X", "L_Y", "MU_MAX", "MU_MIN", "MU_RATE", "PRESETS",
    "ThrusterParams", "VesselParams", "vessel_preset",
]  # fmt: skip


def _finite(name: str, value: object) -> None:
    """A finite real number (int or float), else ConfigError: no bool, string or complex."""
    real_number(name, value)


#: Index of each coefficient in :attr:`VesselParams.d` (the compiled dynamics read them so):
#: d_1 ... d_9 of eq. (14), then the optional cubic terms X_uuu, Y_vvv.
D_XUU, D_YVV, D_YRV, D_YVR, D_YRR, D_NVV, D_NRV, D_NVR, D_NRR, D_XUUU, D_YVVV = range(11)


@dataclass(frozen=True)
class VesselParams:
    """3-DOF manoeuvring model of eq. (13)-(14): inertia, linear and nonlinear damping.

    M = [[m11, 0, 0], [0, m22, m23], [0, m32, m33]] includes added mass and need not be
    symmetric. D_l = -[[X_u, 0, 0], [0, Y_v, Y_r], [0, N_v, N_r]]. The quadratic terms
    are the d_1..d_9 of eq. (14) written as hydrodynamic derivatives (X_|u|u = d_1, ...).
    X_uuu and Y_vvv are optional cubic terms (0 disables them).
    """

    name: str = "A"
    m11: float = 2389.657  # kg
    m22: float = 2533.911  # kg
    m23: float = 62.386  # kg m
    m32: float = 28.141  # kg m
    m33: float = 5068.910  # kg m^2
    X_u: float = -27.632  # kg/s
    Y_v: float = -52.948  # kg/s
    Y_r: float = 24.732  # kg m/s
    N_v: float = 3.525  # kg m/s
    N_r: float = -122.861  # kg m^2/s
    X_uu: float = -110.064  # kg/m      X_|u|u  (d_1)
    Y_vv: float = -116.487  # kg/m      Y_|v|v  (d_2)
    Y_rv: float = -1540.384  # kg       Y_|r|v  (d_3)
    Y_vr: float = 572.141  # kg         Y_|v|r  (d_4)
    Y_rr: float = -115.458  # kg m      Y_|r|r  (d_5)
    N_vv: float = -0.833  # kg          N_|v|v  (d_6)
    N_rv: float = 336.828  # kg m       N_|r|v  (d_7)
    N_vr: float = -121.958  # kg m      N_|v|r  (d_8)
    N_rr: float = -874.428  # kg m^2    N_|r|r  (d_9)
    X_uuu: float = 0.0  # kg s/m^2  cubic surge term (optional)
    Y_vvv: float = 0.0  # kg s/m^2  cubic sway term (optional)
    length: float = 5.0  # m, overall length (hull footprint of asv_gym.hull, rendering)
    beam: float = 2.8  # m, beam (hull footprint of asv_gym.hull, rendering)

    def __post_init__(self) -> None:
        if not isinstance(self.name, str):
            raise ConfigError(f"name must be a string, got {self.name!r}")
        for f in self.__dataclass_fields__:
            if f != "name":
                _finite(f, getattr(self, f))
        if min(self.m11, self.m22, self.m33) <= 0.0:
            raise ConfigError(
                f"m11, m22, m33 must be positive, got {self.m11}, {self.m22}, {self.m33}"
            )
        sym = 0.5 * (self.M + self.M.T)
        if np.linalg.eigvalsh(sym).min() <= 0.0:
            raise ConfigError("the symmetric part of M must be positive definite")
        if self.length <= 0.0 or self.beam <= 0.0:
            raise ConfigError(f"length and beam must be positive, got {self.length}, {self.beam}")

    @cached_property
    def M(self) -> np.ndarray:
        """Inertia matrix including added mass, 3x3 (kg, kg m, kg m^2)."""
        return np.array(
            [[self.m11, 0.0, 0.0], [0.0, self.m22, self.m23], [0.0, self.m32, self.m33]]
        )

    @cached_property
    def M_inv(self) -> np.ndarray:
        return np.linalg.inv(self.M)

    @cached_property
    def D_l(self) -> np.ndarray:
        """Linear damping matrix D_l of eq. (14) (positive entries dissipate)."""
        return -np.array(
            [[self.X_u, 0.0, 0.0], [0.0, self.Y_v, self.Y_r], [0.0, self.N_v, self.N_r]]
        )

    @cached_property
    def d(self) -> np.ndarray:
        """(d_1, ..., d_9) of eq. (14) followed by (X_uuu, Y_vvv); indexed by D_XUU ..."""
        return np.array(
            [
                self.X_uu, self.Y_vv, self.Y_rv, self.Y_vr, self.Y_rr,
                self.N_vv, self.N_rv, self.N_vr, self.N_rr, self.X_uuu, self.Y_vvv,
            ]
        )  # fmt: skip

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(M, M_inv, D_l, d) as contiguous float64 arrays for the compiled kernels."""
        return self.M, self.M_inv, self.D_l, self.d

    def with_(self, **changes: float) -> VesselParams:
        """A copy with some fields changed (validated)."""
        return replace(self, **changes)


_SET_B = dict(
    name="B", m11=2390.0, m22=2448.0, m23=268.1, m32=-23.84, m33=4862.0,
    X_u=-106.6, Y_v=-29.44, Y_r=62.58, N_v=7.34, N_r=-142.7,
    X_uu=-21.39, Y_vv=-172.9, Y_rv=-1517.0, Y_vr=488.7, Y_rr=-198.2,
    N_vv=-4.352, N_rv=437.8, N_vr=-122.0, N_rr=-831.7, X_uuu=-37.43, Y_vvv=-1.338,
)  # fmt: skip

#: Named presets. "A": Set A without cubic terms (default, eq. (14) exactly; a public
#: full-precision copy of Pedersen 2019). "A-cubic": Set A with its cubic terms.
#: "B": Set B of Larsen et al. (2024), App. A (citing Pedersen 2019), with its cubic terms.
PRESETS: dict[str, VesselParams] = {
    "A": VesselParams(),
    "A-cubic": VesselParams(name="A-cubic", X_uuu=-13.965, Y_vvv=-24.313),
    "B": VesselParams(**_SET_B),
}


def vessel_preset(name: str) -> VesselParams:
    """The vessel parameter preset called ``name`` (one of :data:`PRESETS`)."""
    try:
        return PRESETS[name]
    except KeyError:
        raise ConfigError(
            f"unknown vessel preset {name!r}; expected one of {sorted(PRESETS)}"
        ) from None


#: Indices of :meth:`ThrusterParams.array` (the one place of its layout): l_x of thruster i at
#: ``L_X + i`` and l_y at ``L_Y + i`` (m), mu_min, mu_max (N), mu_rate (N/s), alpha_rate
#: (rad/s), deadband (N).
L_X, L_Y, MU_MIN, MU_MAX, MU_RATE, ALPHA_RATE, DEADBAND = 0, 2, 4, 5, 6, 7, 8


@dataclass(frozen=True)
class ThrusterParams:
    """Two azimuth thrusters, eq. (15)-(16), with the limits of the paper's Table I.

    Positions (l_x, l_y) in the body frame; force magnitude mu in [mu_min, mu_max]; rates are
    symmetric. The deadband zeroes the produced force while |mu| < deadband (PROPOSED value:
    no public source; bollard data shows no thrust below 5-20 % motor speed).
    """

    l_x: tuple[float, float] = (1.8, -1.8)  # m, fore and aft thruster
    l_y: tuple[float, float] = (0.0, 0.0)  # m
    mu_min: float = -293.0  # N
    mu_max: float = 500.0  # N
    mu_rate: float = 160.0  # N/s
    alpha_rate: float = math.radians(30.0)  # rad/s
    deadband: float = 10.0  # N, produced force is 0 while |mu| < deadband
    _array: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        for name in ("l_x", "l_y"):  # a pair of numbers (m), kept as a tuple
            v = getattr(self, name)
            if not isinstance(v, tuple | list | np.ndarray) or len(v) != 2:
                raise ConfigError(f"{name} needs two entries (m), got {v!r}")
            object.__setattr__(self, name, tuple(v))
        for name in ("mu_min", "mu_max", "mu_rate", "alpha_rate", "deadband"):
            _finite(name, getattr(self, name))
        for i, (x, y) in enumerate(zip(self.l_x, self.l_y, strict=True)):
            _finite(f"l_x[{i}]", x)
            _finite(f"l_y[{i}]", y)
        if not self.mu_min < 0.0 < self.mu_max:
            raise ConfigError(
                f"need mu_min < 0 < mu_max, got mu_min={self.mu_min}, mu_max={self.mu_max}"
            )
        if self.mu_rate <= 0.0 or self.alpha_rate <= 0.0:
            raise ConfigError(
                f"rates must be positive, got mu_rate={self.mu_rate}, alpha_rate={self.alpha_rate}"
            )
        if not 0.0 <= self.deadband < min(self.mu_max, -self.mu_min):
            raise ConfigError(
                f"deadband must be in [0, min(|mu_min|, mu_max)), got {self.deadband}"
            )
        arr = np.array(
            [*self.l_x, *self.l_y, self.mu_min, self.mu_max, self.mu_rate, self.alpha_rate,
             self.deadband]
        )  # fmt: skip
        object.__setattr__(self, "_array", arr)

    def array(self) -> np.ndarray:
        """(l_x1, l_x2, l_y1, l_y2, mu_min, mu_max, mu_rate, alpha_rate, deadband)."""
        return self._array
