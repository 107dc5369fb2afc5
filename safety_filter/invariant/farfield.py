# ruff: noqa: NPY002  (numba compiles only the legacy np.random API)
"""The far-field table Delta(v, r): how much the backup can close in on an obstacle (A-F).

Far from every obstacle a full backup rollout is more than the check needs: the rollout may
end in the far terminal set T_far = {z : clearance(z) - Delta(z) >= far_exit}, where Delta
bounds how much the backup, started anywhere with ground speed <= v and |r| <= r, can reduce
the hull clearance over its whole future (for every current in the disc, every heading,
thruster state and obstacle radius 1-30 m). This bound is *measured*, not proven: the
table below is the largest closing seen in :func:`measure_closing` (sampled starts in
three families: moving, thrusting and drifting straight at the obstacle; spinning with both
thrusters giving full yaw moment while moving and drifting at it; random) times 1.5 plus
2 m. ``python -m benchmarks.bench_invariant --part farfield --per-bin N`` recomputes and prints it;
``tests/test_invariant.py`` re-samples it. It is valid for the vessel preset it was measured
for (Set A, Table I thrusters, the default backup); other settings get the table disabled
(inf, i.e. full rollouts) unless one is measured for them.
"""

from __future__ import annotations

import math
import sys

import numpy as np
from numba import njit

from asv_gym.params import MU_MAX, MU_MIN, PRESETS, ThrusterParams, VesselParams
from asv_gym.state import ALPHA1, ALPHA2, MU1, MU2, PSI, SURGE, SWAY, X_N, Y_E, YAW_RATE
from safety_filter.invariant.check import candidate_margin
from safety_filter.invariant.params import InvariantParams
from safety_filter.invariant.records import R_BIN, V_BIN, Rollout, plant_of, rollout_of

__all__ = ["FAR_TABLE_A", "R_BIN", "V_BIN", "far_table", "far_table_for", "measure_closing"]

# the bins of the table: V_BIN (m/s) ground speed, R_BIN (rad/s) yaw rate (records.py)
N_V, N_R = 8, 7  # bins: ground speed up to 4 m/s, |r| up to 1.75 rad/s

#: Delta(v, r) (m) for Set A, Table I thrusters and InvariantParams() (rows: speed bins of
#: V_BIN, columns: |r| bins of R_BIN): far_table(measure_closing(n_per_bin=200, seed=0)),
#: i.e. ``python -m benchmarks.bench_invariant --part farfield`` (9600 rollouts, none
#: missed T).
FAR_TABLE_A = np.array(
    [
        [13.53, 13.53, 14.26, 14.26, 16.78, 16.78, 16.78],
        [19.03, 19.03, 19.03, 19.03, 19.03, 19.03, 19.03],
        [25.29, 25.29, 25.29, 25.29, 25.29, 25.29, 25.29],
        [30.70, 30.70, 30.70, 30.70, 30.70, 30.70, 30.70],
        [36.68, 36.68, 36.68, 36.68, 36.68, 36.68, 36.68],
        [41.54, 41.54, 41.54, 41.54, 41.54, 41.54, 41.54],
        [45.19, 45.19, 45.19, 45.19, 45.19, 45.19, 45.19],
        [48.90, 48.90, 48.90, 48.90, 48.90, 48.90, 48.90],
    ]
)


@njit(cache=True)
def _closing_samples(
    n: int, i_v: int, j_r: int, seed: int, roll: Rollout, U_c_hat: float
) -> tuple[float, int]:
    """(largest closing (m), rollouts missing T) of n sampled starts in the bin (i_v, j_r);
    roll.obstacles (1, 3) is overwritten with each start's obstacle, roll.far is empty;
    U_c_hat (m/s) bounds the current."""
    np.random.seed(seed)
    thr = roll.plant.thr
    cmd = np.zeros(4)
    V = np.empty((1, 2))
    z = np.empty(10)
    obs = roll.obstacles
    worst = 0.0
    misses = 0
    for k in range(n):
        r_o = np.random.uniform(1.0, 30.0)
        c0 = np.random.uniform(5.0, 60.0)
        bearing = np.random.uniform(-math.pi, math.pi)
        rho = r_o + roll.r_hull + c0
        obs[0, 0], obs[0, 1], obs[0, 2] = 0.0, 0.0, r_o
        z[X_N], z[Y_E] = rho * math.cos(bearing), rho * math.sin(bearing)
        inward = bearing + math.pi
        family = k % 3  # 0: aligned at the obstacle, 1: spinning at full yaw moment, 2: random
        aligned = family != 2
        psi = inward if family == 0 else np.random.uniform(-math.pi, math.pi)
        z[PSI] = psi
        sp = np.random.uniform(i_v * roll.v_bin, (i_v + 1) * roll.v_bin)
        dirv = inward if aligned else np.random.uniform(-math.pi, math.pi)
        vx, vy = sp * math.cos(dirv), sp * math.sin(dirv)
        c, s = math.cos(psi), math.sin(psi)
        z[SURGE], z[SWAY] = c * vx + s * vy, -s * vx + c * vy
        r_abs = np.random.uniform(j_r * roll.r_bin, (j_r + 1) * roll.r_bin)
        z[YAW_RATE] = r_abs * (1.0 if k % 2 == 0 else -1.0)
        if family == 0:
            z[MU1], z[MU2] = thr[MU_MAX], thr[MU_MAX]
            z[ALPHA1], z[ALPHA2] = 0.0, 0.0
            bc = inward
            uc = U_c_hat
        elif family == 1:
            # both thrusters lateral and opposed, driving the present yaw rate
            z[MU1], z[MU2] = thr[MU_MAX], thr[MU_MAX]
            sgn = 1.0 if z[YAW_RATE] >= 0.0 else -1.0
            z[ALPHA1], z[ALPHA2] = sgn * math.pi / 2, -sgn * math.pi / 2
            bc = inward
            uc = U_c_hat
        else:
            z[MU1], z[MU2] = (
                np.random.uniform(thr[MU_MIN], thr[MU_MAX]),
                np.random.uniform(thr[MU_MIN], thr[MU_MAX]),
            )
            z[ALPHA1], z[ALPHA2] = (
                np.random.uniform(-math.pi, math.pi),
                np.random.uniform(-math.pi, math.pi),
            )
            bc = np.random.uniform(-math.pi, math.pi)
            uc = U_c_hat * math.sqrt(np.random.uniform(0.0, 1.0))
        V[0, 0], V[0, 1] = uc * math.cos(bc), uc * math.sin(bc)
        m = candidate_margin(z, cmd, 0, V, roll, -math.inf)
        if m == -math.inf:
            misses += 1
            continue
        # the rollout's minimum already has the inter-sample bound subtracted
        worst = max(worst, c0 - m)
    return worst, misses


def measure_closing(
    vessel: VesselParams,
    thrusters: ThrusterParams,
    params: InvariantParams | None = None,
    n_per_bin: int = 100,
    seed: int = 0,
    dt: float = 0.01,
) -> tuple[np.ndarray, np.ndarray]:
    """(largest closing (m), rollouts missing the terminal set) per (speed, |r|) bin."""
    p = params if params is not None else InvariantParams()
    obs = np.empty((1, 3))  # each sampled start's obstacle (written by _closing_samples)
    r_hull = p.hull_radius(vessel.length, vessel.beam)
    roll = rollout_of(plant_of(vessel, thrusters), obs, np.empty((0, 0)), p, r_hull, dt)
    worst = np.zeros((N_V, N_R))
    misses = np.zeros((N_V, N_R), dtype=np.int64)
    for i in range(N_V):
        for j in range(N_R):
            w, k = _closing_samples(n_per_bin, i, j, seed + 1000 * i + j, roll, p.U_c_hat)
            worst[i, j], misses[i, j] = w, k
    return worst, misses


def far_table(worst: np.ndarray, misses: np.ndarray) -> np.ndarray:
    """The table used at run time: 1.5 x measured + 2 m, monotone, inf where a rollout missed."""
    t = 1.5 * worst + 2.0
    t[misses > 0] = np.inf
    # monotone in both bins: a bin's bound covers every smaller speed and yaw rate
    t = np.maximum.accumulate(np.maximum.accumulate(t, axis=0), axis=1)
    return t


def far_table_for(
    vessel: VesselParams, thrusters: ThrusterParams, params: InvariantParams, dt: float
) -> np.ndarray:
    """The far-field table valid for these settings, or an empty one (no far field)."""
    ref = InvariantParams()
    same_backup = all(
        getattr(params, f) == getattr(ref, f)
        for f in ("r_hull", "k_r", "yaw_share", "r_T", "mu_T", "angle_T", "v_T", "horizon")
    )
    if (
        params.far_field
        and same_backup
        and params.U_c_hat <= ref.U_c_hat
        and vessel == PRESETS["A"]
        and thrusters == ThrusterParams()
        and dt == 0.01
    ):
        return FAR_TABLE_A
    return np.empty((0, 0))


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    n = int(argv[0]) if argv else 100
    worst, misses = measure_closing(PRESETS["A"], ThrusterParams(), n_per_bin=n)
    np.set_printoptions(precision=2, suppress=True, linewidth=120)
    print("largest closing (m), rows |v_g| bins of", V_BIN, "m/s, columns |r| bins of", R_BIN)
    print(worst)
    print("rollouts that missed the terminal set:", misses.sum())
    print("table:")
    print(repr(far_table(worst, misses)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
