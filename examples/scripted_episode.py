"""A scripted episode of ``ASVFerry-v0``: a small proportional-derivative law, no learning.

The law reads only the typed plant state (``env.unwrapped.s`` and ``eta_d``), never the current.
It asks for a body-frame force from the tracking errors (position in the body frame, heading,
yaw rate), splits it over the two thrusters at l_x = +-1.8 m and turns each force vector into
a (magnitude, azimuth) command. It does not avoid obstacles. Prints a summary and writes a PNG
with :func:`asv_gym.plotting.plot_episode`.

    python examples/scripted_episode.py --seconds 420 --out scripted_episode.png
"""

from __future__ import annotations

import argparse
import math

import gymnasium as gym
import numpy as np

import asv_gym  # registers ASVFerry-v0
from asv_gym.actions import command_to_action
from asv_gym.model import wrap_angle
from asv_gym.plotting import EpisodeRecorder, plot_episode

K_P = 120.0  # N/m, position error gain
K_V = 900.0  # N s/m, velocity error gain
K_PSI = 2500.0  # N m/rad, heading error gain
K_R = 6000.0  # N m s/rad, yaw rate gain


def pd_law(env: asv_gym.env.ASVFerryEnv) -> np.ndarray:
    """Normalised action from a PD law on the errors in the body frame."""
    s, eta_d = env.s, env.eta_d
    psi = s[2]
    c, sn = math.cos(psi), math.sin(psi)
    ex, ey = s[0] - eta_d[0, 0], s[1] - eta_d[0, 1]
    e_b = (c * ex + sn * ey, -sn * ex + c * ey)  # R(psi)^T (p - p_d)
    vd = (c * eta_d[1, 0] + sn * eta_d[1, 1], -sn * eta_d[1, 0] + c * eta_d[1, 1])
    X = -K_P * e_b[0] - K_V * (s[3] - vd[0])
    Y = -K_P * e_b[1] - K_V * (s[4] - vd[1])
    N = -K_PSI * wrap_angle(psi - eta_d[0, 2]) - K_R * (s[5] - eta_d[1, 2])
    lx = env.thruster_params.l_x[0] - env.thruster_params.l_x[1]
    # tau = B f with both thrusters on the centreline: f1 + f2 = (X, Y), l (f1y - f2y) = N
    f = ((0.5 * X, 0.5 * Y + N / lx), (0.5 * X, 0.5 * Y - N / lx))
    mu = np.array([math.hypot(*f[0]), math.hypot(*f[1])])
    alpha = np.array([math.atan2(f[0][1], f[0][0]), math.atan2(f[1][1], f[1][0])])
    return command_to_action(mu, alpha, env.thruster_params.array()).astype(np.float32)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=420.0, help="simulated time (s)")
    ap.add_argument("--out", default="scripted_episode.png", help="PNG file to write")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()

    env = gym.make("ASVFerry-v0")
    u = env.unwrapped
    _, info = env.reset(seed=args.seed)
    rec = EpisodeRecorder("PD law")
    rec.record(info)
    n_steps = round(args.seconds / u.dt)
    ret = 0.0
    for _ in range(n_steps):
        a = pd_law(u)
        _, r, terminated, truncated, info = env.step(a)
        rec.record(info, a, r)
        ret += r
        if terminated or truncated:
            break
    h = rec.history(u.obstacles)
    err = h.position_error()
    print(f"simulated {h.t[-1]:.2f} s in {h.t.size} samples")
    print(f"end: termination={info['termination']!r}, return={ret:.1f}")
    print(f"position error: mean {err.mean():.2f} m, max {err.max():.2f} m")
    print(f"min d = {h.d_min.min():.2f} m, collision steps = {int(h.cost.sum())}")
    plot_episode(h, path=u.scenario, file=args.out, title="ASVFerry-v0, scripted PD law")
    print(f"wrote {args.out}")
    env.close()


if __name__ == "__main__":
    main()
