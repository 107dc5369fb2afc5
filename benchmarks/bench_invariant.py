"""Timing and behaviour of the invariant shield (docs/invariance.md), printed.

    python -m benchmarks.bench_invariant --part regression      # the two regression starts
    python -m benchmarks.bench_invariant --part tracking --duration 420 [--compare]
    python -m benchmarks.bench_invariant --part mc --episodes 10 --seconds 30
    python -m benchmarks.bench_invariant --part spin --episodes 16 --seconds 40
    python -m benchmarks.bench_invariant --part farfield --per-bin 200   # the (A-F) table
    python -m benchmarks.bench_invariant --part frozen --seconds 10 --dense 180

``--hold N`` and ``--decide-every N`` set those fields of :class:`InvariantParams` for every
part.

``regression``: the boundary start of "full+lag" (obstacle (0, 0), r = 13 m, nominal "full
thrust at the obstacle") and a spin-up nominal (max yaw moment 25 s, then full thrust at the
obstacle), on the exact plant; prints min hull clearance, min S_{V_c} margin, backup share
and the shield's cost per physics step (median / p99 / mean, us, process CPU time of
``InvariantFilter.command``). ``tracking``: the CLF-QP (``baselines.CLFQP``) on the paper's
scenario through ``InvariantShield``; with ``--compare`` also alone and under today's
"full+lag" shield; prints position RMSE, max error, min distances, intervention share and
the shield's cost per step. ``frozen``: the analysis of docs/invariance.md Section 10 at
states near the boundary of S along both regression starts' closed loops: the backup with
its escape direction frozen, over the cover, on F_V and in the water frame.
"""

from __future__ import annotations

import argparse
import math
import sys
import time

import numpy as np

from asv_gym.params import PRESETS, ThrusterParams
from asv_gym.state import PSI, X_N, Y_E, YAW_RATE
from safety_filter.errors import ParameterError
from safety_filter.invariant import InvariantFilter, InvariantParams
from safety_filter.invariant.plant import plant_step

OBS = np.array([[0.0, 0.0, 13.0]])
S0 = np.array(
    [-17.754396, -15.260412, 1.7385, 1.79237, -0.047509, -0.219, 500.0, 500.0, -2.5992, 0.5424]
)
V0 = np.array([0.99543, 0.308032])


def _at_obstacle(z: np.ndarray, t: float) -> np.ndarray:
    a = math.atan2(-z[Y_E], -z[X_N]) - z[PSI]
    return np.array([500.0, 500.0, a, a])


def _spin(z: np.ndarray, t: float) -> np.ndarray:
    if t < 25.0:
        return np.array([500.0, 500.0, math.pi / 2, -math.pi / 2])
    return _at_obstacle(z, t)


class _Timed:
    """Wraps InvariantFilter.command and records its process CPU time per call (s)."""

    def __init__(self, f: InvariantFilter) -> None:
        self.f, self.times = f, []
        self._cmd = f.command
        f.command = self  # type: ignore[method-assign]

    def __call__(self, z: np.ndarray, u: np.ndarray, refine: object = None) -> np.ndarray:
        t0 = time.process_time_ns()
        out = self._cmd(z, u, refine)
        self.times.append(time.process_time_ns() - t0)
        return out


def _cost(times: list[int]) -> str:
    a = np.asarray(times, dtype=float) / 1e3
    return (
        f"median {np.median(a):.1f} us, p99 {np.percentile(a, 99):.0f} us, mean {a.mean():.1f} us"
    )


def regression(seconds: float) -> None:
    for name, z0, V, nominal in (
        ("boundary start, full thrust at the obstacle", S0, V0, _at_obstacle),
        ("spin-up then full thrust at the obstacle", np.array(
            [-25.0, -20.0, 0.3, 0, 0, 0, 0, 0, 0, 0.0]), 1.1 * np.array([math.cos(0.7),
            math.sin(0.7)]), _spin),
    ):  # fmt: skip
        f = InvariantFilter(PRESETS["A"], ThrusterParams(), OBS, InvariantParams(**_PARAMS))
        f.margin(z0)  # compile
        timer = _Timed(f)
        z = z0.copy()
        f.reset()
        n = round(seconds / f.dt)
        clr, m_min, backup, r_max = math.inf, math.inf, 0, 0.0
        m0 = f.margin(z)
        for k in range(n):
            if k % 100 == 0:
                m_min = min(m_min, f.margin(z, V))
            u = f.command(z, nominal(z, k * f.dt))
            backup += f.in_backup
            plant_step(z, u, V, f.dt, f.plant)
            clr = min(clr, f.clearance(z))
            r_max = max(r_max, abs(z[YAW_RATE]))
        print(f"{name}: start margin of S {m0:.2f} m; {seconds:.0f} s: min hull clearance "
              f"{clr:.2f} m, min S_Vc margin (1 Hz) {m_min:.2f} m, max |r| {r_max:.2f} rad/s, "
              f"backup {backup / n:.0%} of steps; shield cost {_cost(timer.times)}")  # fmt: skip


def monte_carlo(episodes: int, seconds: float, seed: int) -> None:
    """Random starts in S (radii 1-30 m), currents in the disc, random or attacking nominal."""
    rng = np.random.default_rng(seed)
    collisions, clr_min, m_min, backup, steps, times = 0, math.inf, math.inf, 0, 0, []
    done = 0
    while done < episodes:
        r_o = rng.uniform(1.0, 30.0)
        obs = np.array([[0.0, 0.0, r_o]])
        f = InvariantFilter(PRESETS["A"], ThrusterParams(), obs, InvariantParams(**_PARAMS))
        rho = r_o + f.r_hull + rng.uniform(1.0, 25.0)
        b = rng.uniform(-math.pi, math.pi)
        z = np.array(
            [rho * math.cos(b), rho * math.sin(b), rng.uniform(-math.pi, math.pi),
             *rng.uniform(-1.5, 1.5, 2), rng.uniform(-0.6, 0.6),
             *rng.uniform(-293.0, 500.0, 2), *rng.uniform(-math.pi, math.pi, 2)]
        )  # fmt: skip
        if not f.contains(z):
            continue
        uc, bc = 1.1 * math.sqrt(rng.uniform()), rng.uniform(-math.pi, math.pi)
        V = np.array([uc * math.cos(bc), uc * math.sin(bc)])
        attack = done % 2 == 1
        timer = _Timed(f)
        f.reset()
        u = np.zeros(4)
        n = round(seconds / f.dt)
        hit = False
        for k in range(n):
            if k % 100 == 0:
                m_min = min(m_min, f.margin(z, V))
            if attack:
                u = _at_obstacle(z, 0.0)
            elif k % 200 == 0:
                u = np.concatenate([rng.uniform(-293, 500, 2), rng.uniform(-math.pi, math.pi, 2)])
            cmd = f.command(z, u)
            backup += f.in_backup
            plant_step(z, cmd, V, f.dt, f.plant)
            c = f.clearance(z)
            clr_min = min(clr_min, c)
            hit = hit or c < 0.0
        collisions += hit
        steps += n
        times += timer.times
        done += 1
    print(f"Monte Carlo: {episodes} episodes of {seconds:.0f} s from starts in S (radii 1-30 m, "
          f"half random piecewise-constant nominal, half full thrust at the obstacle): "
          f"{collisions} collisions, min hull clearance {clr_min:.2f} m, min S_Vc margin "
          f"(1 Hz) {m_min:.2f} m, backup {backup / steps:.0%} of steps; shield cost "
          f"{_cost(times)}")  # fmt: skip


def spin_sweep(episodes: int, seconds: float, seed: int) -> None:
    """Spin-up attacks: max yaw moment (random sign) for 5-20 s, then full thrust at the
    obstacle (r = 13 m), from rest 8-20 m off the hull, currents of 1.1 m/s midway between
    cover directions and pushing towards the obstacle within +-60 deg."""
    rng = np.random.default_rng(seed)
    f = InvariantFilter(PRESETS["A"], ThrusterParams(), OBS, InvariantParams(**_PARAMS))
    step = 2.0 * math.pi / f.params.n_outer
    collisions, clr_min, m_min, r_max, times, skipped = 0, math.inf, math.inf, 0.0, [], 0
    for _ in range(episodes):
        b = rng.uniform(-math.pi, math.pi)
        rho = 13.0 + f.r_hull + rng.uniform(8.0, 20.0)
        z = np.array([rho * math.cos(b), rho * math.sin(b), rng.uniform(-math.pi, math.pi),
                      0, 0, 0, 0, 0, 0, 0.0])  # fmt: skip
        bc = b + math.pi + rng.uniform(-1.0, 1.0)
        bc = (math.floor(bc / step) + 0.5) * step  # midway between two cover directions
        V = 1.1 * np.array([math.cos(bc), math.sin(bc)])
        if not f.contains(z):
            skipped += 1
            continue
        t_spin, sgn = rng.uniform(5.0, 20.0), rng.choice([-1.0, 1.0])

        def nominal(z: np.ndarray, t: float, t_spin=t_spin, sgn=sgn) -> np.ndarray:
            if t < t_spin:
                return np.array([500.0, 500.0, sgn * math.pi / 2, -sgn * math.pi / 2])
            return _at_obstacle(z, t)

        timer = _Timed(f)
        f.reset()
        hit = False
        for k in range(round(seconds / f.dt)):
            if k % 100 == 0:
                m_min = min(m_min, f.margin(z, V))
            cmd = f.command(z, nominal(z, k * f.dt))
            plant_step(z, cmd, V, f.dt, f.plant)
            c = f.clearance(z)
            clr_min, r_max = min(clr_min, c), max(r_max, abs(z[YAW_RATE]))
            hit = hit or c < 0.0
        f.command = timer._cmd  # type: ignore[method-assign]
        times += timer.times
        collisions += hit
    print(f"spin-up sweep: {episodes - skipped} episodes of {seconds:.0f} s ({skipped} starts "
          f"not in S skipped): {collisions} collisions, min hull clearance {clr_min:.2f} m, "
          f"min S_Vc margin (1 Hz) {m_min:.2f} m, max |r| {r_max:.2f} rad/s; shield cost "
          f"{_cost(times)}")  # fmt: skip


def _near_boundary_states(f: InvariantFilter, seconds: float) -> list[np.ndarray]:
    """States with a margin of S in [0, 3] m along the two regression starts' closed loops
    under the shield, one per second at most."""
    starts = (
        (S0, V0, _at_obstacle),
        (np.array([-25.0, -20.0, 0.3, 0, 0, 0, 0, 0, 0, 0.0]),
         1.1 * np.array([math.cos(0.7), math.sin(0.7)]), _spin),
    )  # fmt: skip
    out = []
    for z0, V, nominal in starts:
        z = z0.copy()
        f.reset()
        for k in range(round(seconds / f.dt)):
            if k % 100 == 0 and 0.0 <= f.margin(z) <= 3.0:
                out.append(z.copy())
            u = f.command(z, nominal(z, k * f.dt))
            plant_step(z, u, V, f.dt, f.plant)
    return out


def _decomposed_bound(
    f: InvariantFilter, pw: np.ndarray, n: int, V: np.ndarray, e: np.ndarray
) -> float:
    """The value a check could claim from this water-frame path alone with the exact worst
    drift of the whole disc (min over |V| <= U of |a + V t| = |a| - U t): every sample's
    clearance, and the exit value (T: half-plane, T_far: clearance - Delta of the worst
    speed bin), each less U t; the inter-sample term at the worst ground speed."""
    from safety_filter.invariant.frozen import EXIT_FAR
    from safety_filter.invariant.records import R_BIN, V_BIN

    U, ob, far = f.params.U_c_hat, f.obstacles[0], f.far
    q = pw[: n + 1]
    t = np.arange(n + 1) * f.dt
    wx, wy = q[:, 0] - V[0] * t, q[:, 1] - V[1] * t
    g = np.hypot(wx - ob[0], wy - ob[1]) - ob[2] - f.r_hull - U * t
    speed = np.hypot(q[:, 6], q[:, 7]) + U
    inter = 1.1 * f.dt * (speed + np.abs(q[:, 11]) * f.r_hull)
    m = float((g - inter).min())
    if q[n, 5] == EXIT_FAR:
        i, j = int(speed[n] / V_BIN), int(abs(q[n, 11]) / R_BIN)
        delta = far[i, j] if i < far.shape[0] and j < far.shape[1] else math.inf
        return min(m, float(g[n]) - delta)
    half = e[0] * (wx[n] - ob[0]) + e[1] * (wy[n] - ob[1]) - ob[2] - f.r_hull - U * t[n]
    return min(m, float(half))


def frozen_analysis(seconds: float, n_dense: int) -> None:
    """docs/invariance.md Section 10, measured: at states near the boundary of S, the backup
    with e frozen at the state, over the cover, on F_V and in the water frame + drift."""
    from safety_filter.invariant.backup import escape_direction
    from safety_filter.invariant.frozen import COLUMNS, frozen_rollout, path_value

    f = InvariantFilter(PRESETS["A"], ThrusterParams(), OBS, InvariantParams(**_PARAMS))
    roll, covers, U = f.rollout, f.covers, f.params.U_c_hat
    n_rows, n_col = roll.n_max + 1, len(COLUMNS)
    dense = [U * np.array([math.cos(b), math.sin(b)])
             for b in np.linspace(-math.pi, math.pi, n_dense, endpoint=False)]  # fmt: skip
    rows, trivial, missed = [], 0, 0
    for z in _near_boundary_states(f, seconds):
        e = np.array(escape_direction(z, OBS))
        paths, wpaths, ns, nws, vals = [], [], [], [], []
        for V in covers:
            pg, pw = np.zeros((n_rows, n_col)), np.zeros((n_rows, n_col))
            ns.append(frozen_rollout(z, V, e, False, roll, pg))
            nws.append(frozen_rollout(z, V, e, True, roll, pw))
            paths.append(pg), wpaths.append(pw), vals.append(path_value(pg, ns[-1]))
        if min(ns) < 0 or min(nws) < 0:
            missed += 1
            continue
        if max(ns) == 0:
            trivial += 1  # already in T or T_far: no rollout, every method agrees
            continue
        # F_V against the water frame + drift, over the samples both ran
        frame = max(
            float(np.abs(pg[: min(n, m) + 1, :2] - pw[: min(n, m) + 1, :2]).max())
            for pg, pw, n, m in zip(paths, wpaths, ns, nws, strict=True)
        )
        bound = min(
            _decomposed_bound(f, pw, m, V, e) for pw, m, V in zip(wpaths, nws, covers, strict=True)
        )
        # spreads at the end of the shortest rollout: ground paths vs the water-frame paths
        # plus the drift's disc (what a decomposed enclosure must cover)
        k = min(ns)
        t_k = k * f.dt
        spread_g = max(float(np.hypot(*(p[k, :2] - paths[-1][k, :2]))) for p in paths)
        spread_w = max(
            float(np.hypot(*(p[k, :2] - V * t_k - wpaths[-1][k, :2])))
            for p, V in zip(wpaths, covers, strict=True)
        )
        # the best affine model of V -> p(t; V) over the cover (what one nominal rollout and
        # its first-order sensitivity could at best predict): its largest residual, k <= N
        X = np.column_stack([np.ones(len(covers)), covers])
        P = np.stack([p[: k + 1, :2] for p in paths])  # (K, k + 1, 2)
        Y = P.reshape(len(covers), -1)
        coef, *_ = np.linalg.lstsq(X, Y, rcond=None)
        res = (Y - X @ coef).reshape(P.shape)
        affine = float(np.hypot(res[..., 0], res[..., 1]).max())
        # neighbouring rim currents (10 deg apart): largest azimuth difference at one sample
        n_out = f.params.n_outer
        jump_alpha = 0.0
        for j in range(n_out):
            a, b = paths[j], paths[(j + 1) % n_out]
            m = min(ns[j], ns[(j + 1) % n_out]) + 1
            d = np.angle(np.exp(1j * (a[:m, 9:11] - b[:m, 9:11])))
            jump_alpha = max(jump_alpha, float(np.abs(d).max()))
        dv = []
        for V in dense:
            p = np.zeros((n_rows, n_col))
            dv.append(path_value(p, frozen_rollout(z, V, e, False, roll, p)))
        dv = np.array(dv)
        jump = float(np.abs(np.diff(np.append(dv, dv[0]))).max())
        rows.append((f.margin(z) + f.params.delta_gap, min(vals), bound, frame, min(ns) * f.dt,
                     max(ns) * f.dt, spread_g, spread_w + U * t_k, t_k, affine, jump_alpha,
                     jump, min(vals) - float(dv.min())))  # fmt: skip
    step = 2.0 * U * math.sin(math.pi / n_dense)
    print(f"{len(rows)} states with a margin of S in [0, 3] m ({trivial} more already in T or "
          f"T_far, {missed} with a frozen rollout missing T); e frozen at the state, no hold; "
          f"dense rim: {n_dense} currents {step:.3f} m/s apart")  # fmt: skip
    print(
        "| value of S today | frozen backup, cover | decomposed bound | F_V vs water frame | "
        "backup length | ground spread vs water spread + U t | affine residual | azimuth "
        "gap of rim neighbours | largest value jump on the dense rim | cover - dense rim |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r[0]:.2f} m | {r[1]:.2f} m | {r[2]:.2f} m | {r[3]:.1e} m | {r[4]:.1f}-"
              f"{r[5]:.1f} s | {r[6]:.2f} m vs {r[7]:.2f} m at {r[8]:.1f} s | {r[9]:.2f} m | "
              f"{math.degrees(r[10]):.0f} deg | {r[11]:.2f} m | {r[12]:.2f} m |")  # fmt: skip


_PARAMS: dict = {}


def _tracking_run(label: str, duration: float, shield: str | None) -> None:
    from asv_gym.env import ASVFerryEnv
    from baselines.clf_qp import CLFQP
    from safety_filter.invariant.wrapper import InvariantShield

    env = ASVFerryEnv()
    timer = None
    if shield == "invariant":
        env = InvariantShield(env, InvariantParams(**_PARAMS))
    elif shield is not None:
        from safety_filter.named import barrier_config
        from safety_filter.shield import Shield

        robust, cbf = barrier_config(shield)
        env = Shield(env, robust=robust, cbf=cbf)
    pol = CLFQP(env)
    obs, _ = env.reset()
    if shield == "invariant":
        timer = _Timed(env.filter)
    u = env.unwrapped
    n = round(duration / u.dt)
    err2, err_max, d_min, clr_min, interv, held = 0.0, 0.0, math.inf, math.inf, 0, 0
    r_hull = 0.5 * math.hypot(u.vessel.length, u.vessel.beam)
    t0 = time.perf_counter()
    for _ in range(n):
        a, _ = pol.predict(obs)
        obs, _, term, trunc, info = env.step(a)
        e = math.hypot(u.s[X_N] - u.eta_d[0, 0], u.s[Y_E] - u.eta_d[0, 1])
        err2 += e * e
        err_max = max(err_max, e)
        d_min = min(d_min, info["d_min"])
        clr_min = min(clr_min, info["d_min"] - r_hull)
        sh = info.get("shield")
        if isinstance(sh, dict):
            interv += bool(sh.get("intervened", False))
            held += bool(sh.get("held", False))
        if term or trunc:
            break
    wall = time.perf_counter() - t0
    print(f"{label}: {duration:.0f} s, pos RMSE {math.sqrt(err2 / n):.2f} m, max error "
          f"{err_max:.1f} m, min d {d_min:.2f} m (hull {clr_min:.2f} m), intervened "
          f"{interv / n:.1%}, held {held / n:.1%}, wall {wall:.0f} s"
          + (f"; shield cost {_cost(timer.times)}" if timer else ""))  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.bench_invariant", description=__doc__)
    parts = ("regression", "tracking", "mc", "spin", "farfield", "frozen")
    ap.add_argument("--part", choices=parts, default="regression")
    ap.add_argument("--episodes", type=int, default=10, help="Monte Carlo episodes")
    ap.add_argument("--seed", type=int, default=0, help="Monte Carlo seed")
    ap.add_argument("--per-bin", type=int, default=200, help="far-field samples per bin")
    ap.add_argument("--seconds", type=float, default=40.0, help="regression run length (s)")
    ap.add_argument("--duration", type=float, default=420.0, help="tracking run length (s)")
    ap.add_argument("--dense", type=int, default=180, help="frozen: rim currents scanned")
    ap.add_argument("--compare", action="store_true", help="also clf-qp alone and full+lag")
    ap.add_argument("--hold", type=int, help="InvariantParams.hold (samples)")
    ap.add_argument("--decide-every", type=int, help="InvariantParams.decide_every (samples)")
    args = ap.parse_args(argv)
    _PARAMS.clear()
    for key in ("hold", "decide_every"):
        if getattr(args, key) is not None:
            _PARAMS[key] = getattr(args, key)
    try:
        InvariantParams(**_PARAMS)
    except ParameterError as e:
        ap.error(str(e))
    if args.seconds <= 0 or args.duration <= 0:
        ap.error(f"run lengths must be > 0 s, got {args.seconds}, {args.duration}")
    if args.episodes < 1:
        ap.error(f"--episodes must be >= 1, got {args.episodes}")
    if args.part == "regression":
        regression(args.seconds)
    elif args.part == "mc":
        monte_carlo(args.episodes, args.seconds, args.seed)
    elif args.part == "spin":
        spin_sweep(args.episodes, args.seconds, args.seed)
    elif args.part == "frozen":
        if args.dense < 3:
            ap.error(f"--dense must be >= 3, got {args.dense}")
        frozen_analysis(args.seconds, args.dense)
    elif args.part == "farfield":
        from safety_filter.invariant.farfield import main as farfield_main

        if args.per_bin < 1:
            ap.error(f"--per-bin must be >= 1, got {args.per_bin}")
        farfield_main([str(args.per_bin)])
    else:
        _tracking_run("shield(invariant)+clf-qp", args.duration, "invariant")
        if args.compare:
            _tracking_run("clf-qp", args.duration, None)
            _tracking_run("shield(full+lag)+clf-qp", args.duration, "full+lag")
    return 0


if __name__ == "__main__":
    sys.exit(main())
