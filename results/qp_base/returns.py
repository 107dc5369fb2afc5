"""The training reward of policies on the QP base, on paired training episodes.

Each policy runs the same training episodes (:func:`train.agent.make_agent_env` with
``training=True``: the randomisation, 420 s, the cross-track limit, the tracking bonus and the
reward scale of the agent's record, seeded ``--seeds``). It prints the return per agent
decision (return over decisions, the per-decision figure of ``train.compare``) and the pos
RMSE |p - p_d| of each episode, then their means. Policies: a trained agent
(deterministic, ``--agent ZIP``), or a = 0 (``--zero``), optionally with i.i.d. Gaussian
exploration noise of standard deviation ``--noise`` on every decision (SB3's
``DiagGaussian`` with ``log_std`` = log(noise)).

    python results/qp_base/returns.py --record runs/x/seed_0/final.zip --zero --seeds 900 905
    python results/qp_base/returns.py --record R.zip --zero --noise 0.05 --seeds 900 905
    python results/qp_base/returns.py --agent runs/x/seed_0/final.zip --seeds 900 905

``--record`` gives the env settings for ``--zero`` (an agent's zip; default ``--agent``'s).
With an agent trained with ``action_penalty`` the return includes that penalty.
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from train.agent import load_agent, make_agent_env, run_episode


class Constant:
    """a = 0 plus optional i.i.d. Gaussian noise, through SB3's predict seam."""

    def __init__(self, n: int, noise: float, seed: int) -> None:
        self.n, self.noise = n, noise
        self.rng = np.random.default_rng(seed)

    def predict(self, obs, state=None, episode_start=None, deterministic=False):
        """The offset 0, plus noise when ``noise`` > 0, clipped to [-1, 1]."""
        a = self.rng.normal(0.0, self.noise, self.n) if self.noise > 0.0 else np.zeros(self.n)
        return np.clip(a, -1.0, 1.0).astype(np.float32), state


def main() -> None:
    """The command line of the module docstring."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--agent", help="a trained agent's zip (deterministic)")
    ap.add_argument("--zero", action="store_true", help="a = 0 instead of the agent")
    ap.add_argument("--noise", type=float, default=0.0, help="std of the noise on a = 0")
    ap.add_argument("--record", help="the agent zip whose env settings --zero uses")
    ap.add_argument("--seeds", type=int, nargs=2, required=True, metavar=("FIRST", "LAST"))
    args = ap.parse_args()
    record = args.record or args.agent
    if record is None or (args.agent is None and not args.zero):
        ap.error("give --agent ZIP, or --zero with --record ZIP")
    if args.noise < 0.0 or (args.noise > 0.0 and not args.zero):
        ap.error(f"--noise must be >= 0 and goes with --zero, got {args.noise}")
    model, meta = load_agent(record)
    env = make_agent_env(meta, training=True)
    period = meta["decision_period_s"]
    rets, rmses = [], []
    for seed in range(args.seeds[0], args.seeds[1] + 1):
        policy = Constant(2, args.noise, seed) if args.zero else model  # noise seeded per episode
        r = run_episode(policy, env, seed=seed, deterministic=True)
        rets.append(r["return"] / round(r["t"] / period))
        rmses.append(r["pos_err_rms"])
        row = {"seed": seed, "return_per_decision": round(rets[-1], 4), "t": r["t"],
               "pos_rmse": round(rmses[-1], 2), "end": r["termination"]}  # fmt: skip
        print(json.dumps(row), flush=True)
    name = f"a = 0, noise {args.noise}" if args.zero else args.agent
    print(f"{name}: mean return per decision {np.mean(rets):.3f} over {len(rets)} episodes, "
          f"pos RMSE median {np.median(rmses):.2f} m")  # fmt: skip


if __name__ == "__main__":
    main()
