"""How the QP base answers a moving reference offset: one validation case, a few offset signals.

The closed loop is the benchmark's for an agent on the QP base (:func:`benchmarks.agent.ppo_rig`
with the agent's recorded settings, the "full+lag" shield), on one case of the held-out
generator with a validation seed (default 20261218, case ``heldout-001``). The policy is the
agent (deterministic), or the agent's base with a synthetic offset: a slow sinusoid of
amplitude ``--sine`` m (period 30 s, along-track and lateral in quadrature) plus white noise
of standard deviation ``--noise`` m on each decision, or a constant ``--const`` (normalised).
It prints the pos RMSE, the thrust impulse and the statistics (m) of the action times the
authority and of the offset after the agent's dead zone (``qp_residual.deadband``): mean,
standard deviation, standard deviation of the change per decision, 95th percentile of the
size, and the share of decisions with a nonzero value.

    python results/qp_base/offsets.py --agent runs/x/seed_0/final.zip
    python results/qp_base/offsets.py --agent runs/x/seed_0/final.zip --noise 0.003
    python results/qp_base/offsets.py --agent runs/x/seed_0/final.zip --sine 0.5
"""

from __future__ import annotations

import argparse

import numpy as np

from benchmarks.agent import ppo_rig
from benchmarks.runner import run_episode
from benchmarks.suite import HELDOUT_SEED, HeldoutSuite
from train.agent import load_metadata
from train.qp_residual import dead_zone

PERIOD = 300  # decisions (30 s at 0.1 s) of the sinusoid


class Recorder:
    """The policy whose actions are recorded: the agent, or a synthetic offset signal."""

    def __init__(self, agent, L, sine, noise, const, seed=0):
        self.agent, self.L = agent, np.asarray(L, dtype=float)
        self.sine, self.noise, self.const = sine, noise, const
        self.rng = np.random.default_rng(seed)
        self.actions: list[np.ndarray] = []

    def predict(self, obs, state=None, episode_start=None, deterministic=False):
        """The agent's action, or the synthetic one (normalised by the authority L)."""
        if self.sine is None and self.noise is None and self.const is None:
            a, state = self.agent.predict(obs, state, episode_start, deterministic)
            a = np.asarray(a, dtype=float).reshape(-1)
        elif self.const is not None:
            a = np.asarray(self.const, dtype=float)
        else:
            k = 2.0 * np.pi * len(self.actions) / PERIOD
            m = (self.sine or 0.0) * np.array([np.sin(k), np.cos(k)])
            m = m + self.rng.normal(0.0, self.noise or 0.0, 2)
            a = m / self.L
        self.actions.append(a.copy())
        return a.astype(np.float32), state


def main() -> None:
    """The command line of the module docstring."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--agent", required=True, help="a trained agent on the QP base (its zip)")
    ap.add_argument("--suite-seed", type=int, default=20261218)
    ap.add_argument("--case", type=int, default=1, help="index in the suite")
    ap.add_argument("--sine", type=float, help="m, amplitude of the slow sinusoid")
    ap.add_argument("--noise", type=float, help="m, std of the white noise per decision")
    ap.add_argument("--const", type=float, nargs=2, metavar=("A0", "A1"))
    args = ap.parse_args()
    if args.suite_seed == HELDOUT_SEED:
        ap.error("the held-out seed is the final test; give a validation seed")
    case = HeldoutSuite(seed=args.suite_seed).cases()[args.case]
    qp = load_metadata(args.agent)["env_settings"]["qp_residual"]
    L, band = qp.get("offset_max", (10.0, 20.0)), qp.get("deadband", 0.0)
    rig = ppo_rig(args.agent, case.scenario, "full+lag")
    rec = Recorder(rig.policy, L, args.sine, args.noise, args.const)
    rig.policy = rec
    m, _, _ = run_episode(rig, "base", 0)
    raw = np.clip(np.array(rec.actions), -1.0, 1.0)
    eff = np.vectorize(lambda a: dead_zone(float(a), band))(raw)
    print(f"{case.name}: pos RMSE {m.pos_rmse:.2f} m, impulse {m.thrust_impulse / 1e3:.1f} kN s")
    for name, a in (("action x L", raw), ("offset (after the dead zone)", eff)):
        A = a * np.asarray(L, dtype=float)
        print(f"  {name}, (along, lateral) m: mean {A.mean(0).round(2)}, sd {A.std(0).round(2)}, "
              f"sd of the change per decision {np.diff(A, axis=0).std(0).round(3)}, "
              f"|.| p95 {np.percentile(np.abs(A), 95, axis=0).round(2)}, "
              f"nonzero in {100 * np.mean(np.any(a != 0, axis=1)):.1f} % of decisions")  # fmt: skip


if __name__ == "__main__":
    main()
