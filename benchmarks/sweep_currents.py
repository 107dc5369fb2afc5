"""Sweep of the current direction and speed: the paper's controller with robust term "paper"
vs "full", the shield around random and adversarial nominal policies, and braking curves.

Usage (``python benchmarks/sweep_currents.py`` is the same command)::

    python -m benchmarks.sweep_currents                 # 72 directions x {0.5, 1.0, 1.1} m/s
    python -m benchmarks.sweep_currents --quick         # 12 directions x {1.0, 1.1} m/s
    python -m benchmarks.sweep_currents --part shield   # shield sweep and braking curves
    python -m benchmarks.sweep_currents --directions 36 --speeds 1.1 --workers 2
    python -m benchmarks.sweep_currents --csv results/sweep.csv --shield-csv results/shield.csv
    python -m benchmarks.sweep_currents --csv results/sweep.csv --resume   # after an interrupt
    python -m benchmarks.sweep_currents --backend ray --address auto       # on a Ray cluster

``--csv`` / ``--shield-csv`` write the controller / shield rows, each file to a temporary
name and renamed (:mod:`asv_gym.atomic`); their directories are created, or rejected, before
the sweep runs. Until a CSV is written, its finished runs are kept in ``<csv>.journal``
(:mod:`benchmarks.journal`); ``--resume`` runs only the rest. The runs go to ``--workers``
local processes or to Ray (``--backend ray``, ``--address``: :mod:`benchmarks.backend`),
with the same rows either way. Explicit ``--directions`` / ``--speeds`` win over ``--quick``;
``--duration`` / ``--shield-duration`` shorten the runs (smoke tests).

Controller sweep: :func:`asv_gym.scenario.benchmark_scenario` (U_c, beta_c) closed loop with
:class:`baselines.clf_cbf_qp.CLFCBFQP` (robust term by name), 420 s. Figures per robust
term: collisions (min d < 0), min d and min h (worst, median), infeasible-barrier samples
(max-effort fallback), position error |p - p_d| while d < 20 m (the avoidance), and the
mean error over the last 30 s.

Robust-term names take suffixes: "+aw" adds the anti-windup of
:data:`benchmarks.controllers.ANTI_WINDUP` (controller sweep), "+lag" the thrust-lag barrier
with k_tau = :data:`safety_filter.thrust_lag.K_TAU` (:mod:`safety_filter.thrust_lag`).

Shield study (the same current sweep): an obstacle of radius 13 m at the origin, the ferry on
the -x axis heading straight at it (psi = 0) at speed V0 (up to the path speed 1 m/s) with
both thrusters at mu0 = 500 N (alpha = 0, full thrust at the obstacle), at the distance d0
where its barrier is zero (h0 = 0: the hardest start state in the safe set), in the current
(U_c, beta_c); nominal policy "adversarial" (full thrust ahead, always) or "random" (uniform
command in the box, redrawn every 2 s), 120 s. The braking curve is the distance the ferry
needs to stop (ground speed 0) from V0 with the best of three braking manoeuvres under the
force and rate limits.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Callable, Sequence

import numpy as np

from asv_gym.core import Plant, Reference, new_plant_core
from asv_gym.obstacles import obstacle_array
from asv_gym.params import ThrusterParams, VesselParams
from asv_gym.path import reference
from asv_gym.scenario import benchmark_scenario
from asv_gym.state import MU, NU, REF, STATE_SIZE, X_N, Y_E, step_plant_core
from asv_gym.tracking import position_error
from benchmarks.backend import Backend, run_all
from benchmarks.cli_args import (
    OneLineParser,
    add_backend_options,
    at_least,
    backend_from_args,
    check_output,
    engine_errors,
    nonnegative,
    positive,
)
from benchmarks.journal import Journal, journal_beside
from benchmarks.report import write_csv
from safety_filter.named import barrier_config
from safety_filter.params import CBFParams

K_BARRIER = CBFParams().k  # s, k of (58)
R_OBS = 13.0  # m
SHIELD_V0 = (0.0, 0.5, 1.0)  # m/s, start speeds of the shield study (up to the path speed)
CONTROLLER_DURATION = 420.0  # s, a controller run: the paper scenario
SHIELD_DURATION = 120.0  # s, a shield run
QUICK = (12, [1.0, 1.1])  # --quick: directions, U_c (m/s)
PROG = "python -m benchmarks.sweep_currents"


def parse_name(name: str) -> tuple[str, bool, CBFParams]:
    """(robust term, anti-windup, barrier parameters) of a name such as "full+aw+lag"."""
    robust, *variants = name.split("+")
    unknown = set(variants) - {"aw", "lag"}
    if unknown:
        raise ValueError(f"unknown variant(s) {sorted(unknown)} in {name!r}; expected +aw, +lag")
    _, cbf = barrier_config(robust + ("+lag" if "lag" in variants else ""))
    return robust, "aw" in variants, cbf


# ----------------------------------------------------------------------------- controller
def run_controller(job: tuple) -> dict[str, float | str]:
    """One closed-loop run ``(name, U_c m/s, beta_c deg[, duration s])`` of the paper's
    CLF-CBF-QP with robust term ``name`` (a suffix "+aw" adds the anti-windup of
    :data:`benchmarks.controllers.ANTI_WINDUP`); the duration defaults to 420 s."""
    from baselines.clf_cbf_qp import CLFCBFQP
    from baselines.rollout import barrier_values, rollout
    from benchmarks.controllers import ANTI_WINDUP
    from safety_filter.params import CLFParams

    name, U_c, beta_deg, *rest = job
    duration = float(rest[0]) if rest else CONTROLLER_DURATION
    robust, aw, cbf = parse_name(name)
    clf = CLFParams(integrate_below=ANTI_WINDUP) if aw else None
    sc = benchmark_scenario(U_c=U_c, beta_c=math.radians(beta_deg), duration=duration)
    vessel, thr = VesselParams(), ThrusterParams()
    obs = obstacle_array(sc.obstacles)
    pol = CLFCBFQP(vessel=vessel, thrusters=thr, obstacles=obs, robust=robust, clf=clf,
                   cbf=cbf)  # fmt: skip
    tr = rollout(pol, sc, vessel, thr)
    h, d = barrier_values(tr.s, obs[0], K_BARRIER)
    err = position_error(tr.s[:, 0:2], tr.eta_d[:, 0:2])
    near = d < 20.0
    last = tr.t >= tr.t[-1] - 30.0
    cnt = pol.counters
    return {
        "name": name, "U_c": U_c, "beta": beta_deg, "min_d": float(d.min()),
        "min_h": float(h.min()), "infeasible": cnt["infeasible"], "fallback": cnt["fallback"],
        "err_avoid_max": float(err[near].max()) if near.any() else 0.0,
        "err_avoid_mean": float(err[near].mean()) if near.any() else 0.0,
        "err_final": float(err[last].mean()), "wall": tr.wall_time,
    }  # fmt: skip


def controller_table(rows: list[dict], names: list[str], speeds: list[float]) -> str:
    """The side-by-side summary table."""
    lines = [
        f"{'U_c':>5} {'robust':>6} {'runs':>4} {'coll':>4} {'min d worst':>11} "
        f"{'min d med':>9} {'min h worst':>11} {'min h med':>9} {'infeas tot':>10} "
        f"{'infeas max':>10} {'err avoid max':>13} {'err avoid med':>13} {'err end med':>11}"
    ]
    for U in speeds:
        for n in names:
            r = [x for x in rows if x["name"] == n and x["U_c"] == U]
            if not r:
                continue
            md = np.array([x["min_d"] for x in r])
            mh = np.array([x["min_h"] for x in r])
            inf = np.array([x["infeasible"] for x in r])
            ea = np.array([x["err_avoid_max"] for x in r])
            ef = np.array([x["err_final"] for x in r])
            lines.append(
                f"{U:5.2f} {n:>6} {len(r):4d} {int((md < 0).sum()):4d} {md.min():11.2f} "
                f"{np.median(md):9.2f} {mh.min():11.2f} {np.median(mh):9.2f} {int(inf.sum()):10d} "
                f"{int(inf.max()):10d} {ea.max():13.1f} {np.median(ea):13.1f} {np.median(ef):11.2f}"
            )
    return "\n".join(lines)


# ----------------------------------------------------------------------------- braking
def stopping_distance(
    V0: float, U_c: float, mu0: float, strategy: str, vessel: VesselParams, thr: ThrusterParams,
    dt: float = 0.01,
) -> float:  # fmt: skip
    """Ground distance (m) to stop from surge speed V0 (m/s) heading into a following current
    U_c (m/s) with both thrusters at mu0 (N), alpha = 0, under the rate limits.

    Straight surge motion with v = r = 0 and the current along the heading is exact for the
    3-DOF model (13) (sway and yaw are not excited). Strategies: "reverse" ramps mu to mu_min,
    "rotate" slews alpha to pi and then ramps mu to mu_max, "greedy" picks each sample the
    rate-feasible (mu, alpha) change that minimises the surge force mu cos(alpha).
    """
    m11, Xu, Xuu, Xuuu = vessel.m11, vessel.X_u, vessel.X_uu, vessel.X_uuu
    dmu, dal = thr.mu_rate * dt, thr.alpha_rate * dt
    u, x, mu, al = V0, 0.0, mu0, 0.0
    for _ in range(int(200.0 / dt)):
        if u <= 0.0:
            return x
        if strategy == "reverse":
            mu = max(mu - dmu, thr.mu_min)
        elif strategy == "rotate":
            if al < math.pi:
                al = min(al + dal, math.pi)
            else:
                mu = min(mu + dmu, thr.mu_max)
        else:
            best = (math.inf, mu, al)
            for m in (max(mu - dmu, thr.mu_min), mu, min(mu + dmu, thr.mu_max)):
                for a in (al - dal, al, al + dal):
                    f = m * math.cos(a)
                    if f < best[0] - 1e-12:
                        best = (f, m, a)
            _, mu, al = best
        tau = 2.0 * mu * math.cos(al)
        ur = u - U_c
        drag = -(Xu + Xuu * abs(ur) + Xuuu * ur * ur) * ur
        u += dt * (tau - drag) / m11
        x += dt * u
    return math.inf


def braking_table(vessel: VesselParams, thr: ThrusterParams) -> tuple[str, dict]:
    """Stopping distance (m) vs speed for U_c in {0, 0.5, 1.0} m/s and mu0 in {0, 500} N."""
    speeds = [0.5, 1.0, 1.5, 2.0, 2.5]
    lines = [f"{'U_c':>4} {'mu0':>5} " + " ".join(f"V0={v:<4}" for v in speeds) + "   (best of 3)"]
    curves = {}
    for U_c in (0.0, 0.5, 1.0):
        for mu0 in (0.0, 500.0):
            row = []
            for V0 in speeds:
                s = min(stopping_distance(V0, U_c, mu0, st, vessel, thr)
                        for st in ("reverse", "rotate", "greedy"))  # fmt: skip
                row.append(s)
            curves[(U_c, mu0)] = (speeds, row)
            lines.append(f"{U_c:4.1f} {mu0:5.0f} " + " ".join(f"{s:7.1f}" for s in row))
    lines.append("h >= 0 (d >= k V0):  " + " ".join(f"{K_BARRIER * v:7.1f}" for v in speeds))
    return "\n".join(lines), curves


# ----------------------------------------------------------------------------- shield
def _start_state(V0: float, d0: float, mu0: float) -> np.ndarray:
    s = np.zeros(STATE_SIZE)
    s[X_N] = -(R_OBS + d0)  # x_N (m)
    s[NU] = (V0, 0.0, 0.0)  # u (m/s), v, r
    s[MU] = mu0
    return s


def boundary_distance(filt: object, V0: float, mu0: float) -> float:
    """The start distance d0 (m) at which the filter's barrier is zero (h0 = 0), by bisection
    (h grows with d0 for a fixed speed and thrust)."""
    nom = np.array([mu0, mu0, 0.0, 0.0])
    lo, hi = 0.0, 200.0
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        filt.filter(_start_state(V0, mid, mu0), nom)
        lo, hi = (lo, mid) if filt.h[0] >= 0.0 else (mid, hi)
    return hi


def run_shield(job: tuple) -> dict[str, float | str]:
    """One shield run ``(name, kind, V0, U_c, beta_c deg, seed[, duration s])``: nominal
    ``kind`` from the barrier's zero at speed V0 (m/s) with full thrust at the obstacle, in
    the current (U_c m/s, beta_c deg), for the duration (default 120 s)."""
    from safety_filter.filter import RobustCBFFilter

    name, kind, V0, U_c, beta_deg, seed, *rest = job
    duration = float(rest[0]) if rest else SHIELD_DURATION
    robust, _, cbf = parse_name(name)
    vessel, thr = VesselParams(), ThrusterParams()
    obs = np.array([[0.0, 0.0, R_OBS]])
    filt = RobustCBFFilter(vessel, thr, obs, T=0.01, robust=robust, cbf=cbf)
    d0 = boundary_distance(filt, V0, thr.mu_max)
    filt.reset_counters()
    rng = np.random.default_rng(seed)
    s = _start_state(V0, d0, thr.mu_max)
    beta = math.radians(beta_deg)
    V_c = U_c * np.array([math.cos(beta), math.sin(beta)])
    # the benchmark path only advances the reference state (unused by the filter)
    sc = benchmark_scenario()
    br, coef, spd = sc.path.breaks, sc.path.coef, sc.speed.array()
    plant = new_plant_core(Plant(*vessel.arrays(), thr.array()), Reference(br, coef, spd))
    eta_d = reference(br, coef, s[REF])
    tau = np.zeros(3)
    nom = np.array([thr.mu_max, thr.mu_max, 0.0, 0.0])
    min_d, min_h = math.inf, math.inf
    for i in range(round(duration / 0.01)):
        if kind == "random" and i % 200 == 0:
            mu_n = rng.uniform(thr.mu_min, thr.mu_max, 2)
            nom = np.array([*mu_n, *rng.uniform(-np.pi, np.pi, 2)])
        cmd = filt.filter(s, nom)
        min_h = min(min_h, float(filt.h[0]))
        step_plant_core(plant, V_c, 0.01, s, cmd, eta_d, tau)
        min_d = min(min_d, math.hypot(s[X_N], s[Y_E]) - R_OBS)
    c = filt.counters
    return {"name": name, "kind": kind, "d0": d0, "V0": V0, "U_c": U_c, "beta": beta_deg,
            "min_d": min_d, "min_h": min_h, "infeasible": c["infeasible"],
            "interventions": c["interventions"], "steps": c["steps"]}  # fmt: skip


def shield_jobs(
    names: list[str], speeds: list[float], betas: list[float], duration: float = SHIELD_DURATION
) -> list[tuple]:
    """Every name x nominal x V0 in SHIELD_V0 x current (U_c, beta_c)."""
    return [(name, kind, V0, U_c, beta, seed, duration)
            for name in names for kind, seed in (("adversarial", 0), ("random", 1))
            for V0 in SHIELD_V0 for U_c in speeds for beta in betas]  # fmt: skip


def shield_table(rows: list[dict], names: list[str]) -> str:
    """Per robust name, nominal and V0: the start distance, collisions over the current
    sweep, min d (worst, median), min h worst, infeasible samples and interventions."""
    lines = [f"{'robust':>13} {'nominal':>11} {'V0':>4} {'d0':>6} {'runs':>4} {'coll':>4} "
             f"{'min d worst':>11} {'min d med':>9} {'min h worst':>11} {'infeas tot':>10} "
             f"{'infeas max':>10} {'interv %':>8}"]  # fmt: skip
    for n in names:
        for kind in ("adversarial", "random"):
            for V0 in SHIELD_V0:
                r = [x for x in rows if x["name"] == n and x["kind"] == kind and x["V0"] == V0]
                if not r:
                    continue
                md = np.array([x["min_d"] for x in r])
                inf = np.array([x["infeasible"] for x in r])
                iv = sum(x["interventions"] for x in r) / sum(x["steps"] for x in r)
                lines.append(
                    f"{n:>13} {kind:>11} {V0:4.1f} {r[0]['d0']:6.2f} {len(r):4d} "
                    f"{int((md < 0).sum()):4d} {md.min():11.2f} {np.median(md):9.2f} "
                    f"{min(x['min_h'] for x in r):11.2f} {int(inf.sum()):10d} "
                    f"{int(inf.max()):10d} {100.0 * iv:8.1f}"
                )
    return "\n".join(lines)


# ----------------------------------------------------------------------------- main
def _parser() -> argparse.ArgumentParser:
    ap = OneLineParser(
        prog=PROG,
        description=__doc__,
        formatter_class=argparse.RawTextHelpFormatter,
    )
    count, seconds, speed = at_least(1), positive("seconds"), nonnegative("m/s")
    ap.add_argument(
        "--directions",
        type=count,
        default=None,
        help="current directions beta_c (default 72; --quick: 12)",
    )
    ap.add_argument(
        "--speeds",
        type=speed,
        nargs="+",
        default=None,
        help="U_c (m/s) (default 0.5 1.0 1.1; --quick: 1.0 1.1)",
    )
    ap.add_argument(
        "--robust",
        nargs="+",
        default=["paper", "full"],
        help="robust term names of the controller sweep (suffixes +aw, +lag)",
    )
    ap.add_argument(
        "--shield-robust",
        nargs="+",
        default=["paper", "full", "full+lag"],
        help="robust term names of the shield sweep (suffix +lag)",
    )
    ap.add_argument("--quick", action="store_true", help="12 directions x {1.0, 1.1} m/s")
    ap.add_argument(
        "--workers",
        type=count,
        default=2,
        help="processes, or CPUs of a local Ray instance (default 2)",
    )
    ap.add_argument("--part", choices=["controller", "shield", "all"], default="controller")
    ap.add_argument(
        "--duration",
        type=seconds,
        default=CONTROLLER_DURATION,
        help="length of a controller run (s)",
    )
    ap.add_argument(
        "--shield-duration",
        type=seconds,
        default=SHIELD_DURATION,
        help="length of a shield run (s)",
    )
    ap.add_argument("--csv", type=str, default=None, help="write the controller rows here")
    ap.add_argument("--shield-csv", type=str, default=None, help="write the shield rows here")
    ap.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_backend_options(ap, resume="<csv>.journal beside --csv / --shield-csv")
    return ap  # fmt: skip


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    """Parse and validate the command line (a bad argument exits with status 2)."""
    ap = _parser()
    a = ap.parse_args(argv)
    n_dir, speeds = QUICK if a.quick else (72, [0.5, 1.0, 1.1])
    a.directions = a.directions if a.directions is not None else n_dir
    a.speeds = a.speeds if a.speeds is not None else speeds
    for opt, names in (("--robust", a.robust), ("--shield-robust", a.shield_robust)):
        for name in names:
            try:
                parse_name(name)
            except ValueError as exc:
                ap.error(f"{opt}: {exc}")
    for opt, path in (("--csv", a.csv), ("--shield-csv", a.shield_csv)):
        if path is not None:
            check_output(ap, opt, path)  # before the sweep, not after it
    if a.resume:
        for part, opt, path in (("controller", "--csv", a.csv),
                                ("shield", "--shield-csv", a.shield_csv)):  # fmt: skip
            if a.part in (part, "all") and path is None:
                ap.error(f"--resume needs {opt} (the journal of the {part} runs is beside it)")
    a.engine = backend_from_args(ap, a)
    return a


def _run(a: argparse.Namespace, fn: Callable[[tuple], dict], jobs: list[tuple],
         csv: str | None) -> list[dict]:  # fmt: skip
    """``fn`` over ``jobs`` on the chosen engine, rows in job order; with ``csv`` the
    finished runs are journalled beside it (and skipped with ``--resume``)."""
    engine: Backend = a.engine
    journal = Journal(journal_beside(csv), resume=a.resume) if csv else None
    try:
        with engine_errors(PROG):
            return run_all(engine, fn, jobs, journal, not a.no_progress, desc="runs")
    finally:
        if journal is not None:
            journal.close()


def _write(path: str, rows: list[dict]) -> None:
    """The CSV of ``rows``, then (the rows are safe in it) the end of its journal."""
    print(f"wrote {write_csv(path, rows)}")
    journal_beside(path).unlink(missing_ok=True)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the sweep; returns the exit status."""
    a = parse_args(argv)
    n_dir, speeds = a.directions, a.speeds
    if a.part in ("controller", "all"):
        betas = [-180.0 + 360.0 * i / n_dir for i in range(n_dir)]
        jobs = [(n, U, b, a.duration) for U in speeds for b in betas for n in a.robust]
        t0 = time.perf_counter()
        rows = _run(a, run_controller, jobs, a.csv)
        print(f"controller sweep: {n_dir} directions x U_c {speeds}, {len(jobs)} runs, "
              f"{time.perf_counter() - t0:.0f} s wall")  # fmt: skip
        print(controller_table(rows, a.robust, speeds))
        for n in a.robust:
            bad = sorted({x["beta"] for x in rows if x["name"] == n and x["min_d"] < 0})
            print(f"collision directions ({n}): {bad}")
        if a.csv:
            _write(a.csv, rows)
    if a.part in ("shield", "all"):
        vessel, thr = VesselParams(), ThrusterParams()
        text, _ = braking_table(vessel, thr)
        print("stopping distance (m), heading into a following current U_c, from mu0:")
        print(text)
        names = a.shield_robust
        betas = [-180.0 + 360.0 * i / n_dir for i in range(n_dir)]
        jobs = shield_jobs(names, speeds, betas, a.shield_duration)
        t0 = time.perf_counter()
        rows = _run(a, run_shield, jobs, a.shield_csv)
        print(f"shield sweep: {n_dir} directions x U_c {speeds} x V0 {list(SHIELD_V0)}, "
              f"{len(jobs)} runs, {time.perf_counter() - t0:.0f} s wall")  # fmt: skip
        print(shield_table(rows, names))
        for n in names:
            bad = [(x["kind"], x["V0"], x["U_c"], x["beta"]) for x in rows
                   if x["name"] == n and x["min_d"] < 0]  # fmt: skip
            print(f"collisions ({n}): {len(bad)}" + (f", e.g. {bad[:6]}" if bad else ""))
        if a.shield_csv:
            _write(a.shield_csv, rows)
    return 0


if __name__ == "__main__":
    sys.exit(main())
