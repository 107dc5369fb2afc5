"""Episode records and plots (matplotlib, headless): the panels of the paper's Figs. 1-5.

:class:`EpisodeRecorder` collects an episode from the env's infos (or from the env itself)
into a :class:`History` of arrays. The per-panel functions take an ``Axes`` (or a few) and one
or several histories, so runs can be overlaid (e.g. robust vs non-robust CBF):

- :func:`plot_track`: North-East track with the path and obstacles (Fig. 1),
- :func:`plot_pose`: x, y, psi against their references (Fig. 2),
- :func:`plot_velocities`: u, v, r against the desired body velocities (Fig. 3),
- :func:`plot_thrusters`: forces mu_i and azimuths alpha_i (Fig. 4),
- :func:`plot_barrier`: d of eq. (57) or h = d + k d_dot of eq. (58) (Fig. 5).

:func:`plot_episode` puts all of them in one figure and optionally writes it to a file.
Angles are plotted in degrees; everything else in SI units.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Circle as CirclePatch

from asv_gym.obstacles import Circle, obstacle_array
from asv_gym.path import Path
from asv_gym.scenario import Scenario
from asv_gym.state import X_N, Y_E
from safety_filter.params import K_BARRIER  # s, k of eq. (58), Table I (defined there)

__all__ = [
    "K_BARRIER",
    "EpisodeRecorder",
    "History",
    "plot_barrier",
    "plot_episode",
    "plot_pose",
    "plot_thrusters",
    "plot_track",
    "plot_velocities",
    "run_episode",
]


@dataclass(frozen=True)
class History:
    """One episode as arrays over N samples (SI units, radians).

    ``state`` (N, 13) follows :mod:`asv_gym.state`; ``eta_d`` (N, 3, 3) holds eta_d,
    eta_d_dot, eta_d_ddot; ``distances`` (N, n) the d_j of eq. (57); ``action`` (N, 4) is
    NaN where no action was recorded (the reset sample); ``obstacles`` (n, 3) is x, y, r (m).
    """

    t: np.ndarray
    state: np.ndarray
    eta_d: np.ndarray
    distances: np.ndarray
    cost: np.ndarray
    reward: np.ndarray
    action: np.ndarray
    obstacles: np.ndarray
    label: str = ""

    @property
    def eta(self) -> np.ndarray:
        return self.state[:, 0:3]

    @property
    def nu(self) -> np.ndarray:
        return self.state[:, 3:6]

    @property
    def mu(self) -> np.ndarray:
        return self.state[:, 6:8]

    @property
    def alpha(self) -> np.ndarray:
        return self.state[:, 8:10]

    @property
    def ref(self) -> np.ndarray:
        """(theta, u_d, u_d_dot) of (37)-(38)."""
        return self.state[:, 10:13]

    @property
    def d_min(self) -> np.ndarray:
        """min_j d_j (m) per sample (inf without obstacles)."""
        if self.distances.shape[1] == 0:
            return np.full(self.t.shape, math.inf)
        return self.distances.min(axis=1)

    def d_dot(self) -> np.ndarray:
        """(N, n) time derivative of d_j: J(eta) nu with J = dd/deta R(psi), eq. (58)."""
        p = self.state[:, 0:2]
        psi, u, v = self.state[:, 2], self.state[:, 3], self.state[:, 4]
        xdot = np.cos(psi) * u - np.sin(psi) * v
        ydot = np.sin(psi) * u + np.cos(psi) * v
        out = np.empty((self.t.size, self.obstacles.shape[0]))
        for j, (ox, oy, _) in enumerate(self.obstacles):
            dx, dy = ox - p[:, 0], oy - p[:, 1]
            rho = np.maximum(np.hypot(dx, dy), 1e-9)
            out[:, j] = -(dx * xdot + dy * ydot) / rho
        return out

    def h(self, k: float = K_BARRIER) -> np.ndarray:
        """(N, n) barrier h_j = d_j + k d_dot_j of eq. (58) (m), k in s."""
        return self.distances + k * self.d_dot()

    def position_error(self) -> np.ndarray:
        """|p - p_d| (m) per sample."""
        return np.hypot(*(self.state[:, 0:2] - self.eta_d[:, 0, 0:2]).T)


class EpisodeRecorder:
    """Collects samples from infos (:meth:`record`) or from the env (:meth:`record_env`)."""

    def __init__(self, label: str = "") -> None:
        self.label = label
        self._t: list[float] = []
        self._s: list[np.ndarray] = []
        self._eta_d: list[np.ndarray] = []
        self._d: list[np.ndarray] = []
        self._cost: list[float] = []
        self._r: list[float] = []
        self._a: list[np.ndarray] = []
        self._obstacles: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self._t)

    def record(
        self,
        info: dict[str, Any],
        action: Any = None,
        reward: float | None = None,
    ) -> None:
        """Append one sample from an env info (``"t"``, ``"state"``, ``"eta_d"``, ...)."""
        self._t.append(float(info["t"]))
        self._s.append(np.array(info["state"], dtype=float))
        self._eta_d.append(np.array(info["eta_d"], dtype=float))
        self._d.append(np.array(info.get("distances", ()), dtype=float))
        self._cost.append(float(info.get("cost", 0.0)))
        self._r.append(math.nan if reward is None else float(reward))
        self._a.append(
            np.full(4, math.nan) if action is None else np.asarray(action, dtype=float).copy()
        )

    def record_env(self, env: Any, action: Any = None, reward: float | None = None) -> None:
        """Append one sample read from the (unwrapped) env's typed state."""
        u = env.unwrapped
        if self._obstacles is None:
            self._obstacles = np.array(u.obstacles, dtype=float).reshape(-1, 3)
        obs = np.asarray(u.obstacles, dtype=float).reshape(-1, 3)
        d = np.hypot(obs[:, 0] - u.s[X_N], obs[:, 1] - u.s[Y_E]) - obs[:, 2]
        self.record(
            {
                "t": u.t,
                "state": u.s,
                "eta_d": u.eta_d,
                "distances": d,
                "cost": float(np.any(d < 0)),
            },
            action,
            reward,
        )

    def history(self, obstacles: Any = None) -> History:
        """The samples so far as a :class:`History` (obstacles default to the env's)."""
        if obstacles is None:
            obstacles = self._obstacles if self._obstacles is not None else np.zeros((0, 3))
        n = self._d[0].size if self._d else 0
        return History(
            t=np.array(self._t),
            state=np.array(self._s).reshape(-1, 13),
            eta_d=np.array(self._eta_d).reshape(-1, 3, 3),
            distances=np.array(self._d).reshape(-1, n),
            cost=np.array(self._cost),
            reward=np.array(self._r),
            action=np.array(self._a).reshape(-1, 4),
            obstacles=_obstacle_rows(obstacles),
            label=self.label,
        )


def run_episode(
    env: Any,
    policy: Callable[[np.ndarray, Any], Any],
    *,
    seed: int | None = None,
    options: dict[str, Any] | None = None,
    max_steps: int | None = None,
    label: str = "",
) -> History:
    """Run ``policy(obs, env.unwrapped) -> action`` for one episode and record it."""
    rec = EpisodeRecorder(label)
    obs, info = env.reset(seed=seed, options=options)
    rec._obstacles = np.array(env.unwrapped.obstacles, dtype=float).reshape(-1, 3)
    rec.record(info)
    n = 0
    while max_steps is None or n < max_steps:
        a = policy(obs, env.unwrapped)
        obs, r, terminated, truncated, info = env.step(a)
        rec.record(info, a, r)
        n += 1
        if terminated or truncated:
            break
    return rec.history()


# ---------------------------------------------------------------------------------- panels
def _runs(runs: History | Sequence[History]) -> list[History]:
    return [runs] if isinstance(runs, History) else list(runs)


def _label(h: History, labels: Sequence[str] | None, i: int) -> str:
    if labels is not None:
        return labels[i]
    return h.label or (f"run {i + 1}" if i else "")


def _obstacle_rows(obstacles: Any) -> np.ndarray:
    if obstacles is None:
        return np.zeros((0, 3))
    if isinstance(obstacles, Scenario):
        obstacles = obstacles.obstacles
    if len(obstacles) and isinstance(obstacles[0], Circle):
        return obstacle_array(list(obstacles))
    return np.asarray(obstacles, dtype=float).reshape(-1, 3)


def _path_points(path: Any) -> np.ndarray | None:
    if path is None:
        return None
    if isinstance(path, Scenario):
        path = path.path
    if isinstance(path, Path):
        return path.sample(400)
    return np.asarray(path, dtype=float).reshape(-1, 2)


def plot_track(
    ax: Axes,
    runs: History | Sequence[History],
    *,
    path: Any = None,
    obstacles: Any = None,
    labels: Sequence[str] | None = None,
    heading_every: float | None = 20.0,
) -> Axes:
    """North-East plot (East right, North up): tracks, path, obstacles, heading marks every
    ``heading_every`` s (Fig. 1). ``path`` is a Path, Scenario or (n, 2) points; without it
    the first run's reference p_d is drawn."""
    rs = _runs(runs)
    pts = _path_points(path)
    if pts is None and rs:
        pts = rs[0].eta_d[:, 0, 0:2]
    if pts is not None:
        ax.plot(pts[:, 1], pts[:, 0], "k--", lw=1.0, label="path p_d")
    obs = (
        _obstacle_rows(obstacles)
        if obstacles is not None
        else (rs[0].obstacles if rs else np.zeros((0, 3)))
    )
    for x, y, r in obs:
        ax.add_patch(CirclePatch((y, x), r, fc="tab:red", ec="darkred", alpha=0.3))
    for i, h in enumerate(rs):
        (line,) = ax.plot(h.eta[:, 1], h.eta[:, 0], lw=1.3, label=_label(h, labels, i) or "p")
        if heading_every and h.t.size > 1:
            dt = max(h.t[1] - h.t[0], 1e-12)
            idx = np.arange(0, h.t.size, max(1, round(heading_every / dt)))
            psi = h.eta[idx, 2]
            ax.quiver(
                h.eta[idx, 1], h.eta[idx, 0], np.sin(psi), np.cos(psi), color=line.get_color(),
                angles="xy", scale_units="xy", scale=0.2, width=0.004,
            )  # fmt: skip
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("East (m)")
    ax.set_ylabel("North (m)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    return ax


def plot_pose(
    axes: Sequence[Axes], runs: History | Sequence[History], labels: Sequence[str] | None = None
) -> Sequence[Axes]:
    """x (m), y (m), psi (deg) against eta_d of (36) on three axes (Fig. 2)."""
    rs = _runs(runs)
    names = ("x_N (m)", "y_E (m)", "psi (deg)")
    for k, ax in enumerate(axes[:3]):
        for i, h in enumerate(rs):
            f = np.degrees if k == 2 else np.asarray
            (line,) = ax.plot(h.t, f(h.eta[:, k]), lw=1.2, label=_label(h, labels, i) or None)
            ax.plot(h.t, f(h.eta_d[:, 0, k]), "--", lw=0.9, color=line.get_color(), alpha=0.7)
        ax.set_ylabel(names[k])
        ax.grid(True, alpha=0.3)
    axes[min(2, len(axes) - 1)].set_xlabel("t (s)")
    return axes


def plot_velocities(
    axes: Sequence[Axes], runs: History | Sequence[History], labels: Sequence[str] | None = None
) -> Sequence[Axes]:
    """u, v (m/s), r (deg/s) against the desired body velocity R(psi)^T eta_d_dot (Fig. 3)."""
    rs = _runs(runs)
    names = ("u (m/s)", "v (m/s)", "r (deg/s)")
    for i, h in enumerate(rs):
        psi = h.eta[:, 2]
        c, s = np.cos(psi), np.sin(psi)
        xd, yd = h.eta_d[:, 1, 0], h.eta_d[:, 1, 1]
        desired = (c * xd + s * yd, -s * xd + c * yd, np.degrees(h.eta_d[:, 1, 2]))
        actual = (h.nu[:, 0], h.nu[:, 1], np.degrees(h.nu[:, 2]))
        for k, ax in enumerate(axes[:3]):
            (line,) = ax.plot(h.t, actual[k], lw=1.2, label=_label(h, labels, i) or None)
            ax.plot(h.t, desired[k], "--", lw=0.9, color=line.get_color(), alpha=0.7)
    for k, ax in enumerate(axes[:3]):
        ax.set_ylabel(names[k])
        ax.grid(True, alpha=0.3)
    axes[min(2, len(axes) - 1)].set_xlabel("t (s)")
    return axes


def plot_thrusters(
    axes: Sequence[Axes],
    runs: History | Sequence[History],
    labels: Sequence[str] | None = None,
    limits: tuple[float, float] | None = (-293.0, 500.0),
) -> Sequence[Axes]:
    """Forces mu_1, mu_2 (N) on axes[0] and azimuths alpha_1, alpha_2 (deg) on axes[1]
    (Fig. 4); ``limits`` (N) are drawn as dotted lines."""
    rs = _runs(runs)
    for i, h in enumerate(rs):
        lab = _label(h, labels, i)
        for j, style in ((0, "-"), (1, "--")):
            tag = f"{lab} " if lab else ""
            axes[0].plot(h.t, h.mu[:, j], style, lw=1.1, label=f"{tag}mu_{j + 1}")
            axes[1].plot(h.t, np.degrees(h.alpha[:, j]), style, lw=1.1, label=f"{tag}alpha_{j + 1}")
    if limits is not None:
        for v in limits:
            axes[0].axhline(v, color="gray", ls=":", lw=0.8)
    axes[0].set_ylabel("mu (N)")
    axes[1].set_ylabel("alpha (deg)")
    for ax in axes[:2]:
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, ncol=2)
    axes[1].set_xlabel("t (s)")
    return axes


def plot_barrier(
    ax: Axes,
    runs: History | Sequence[History],
    labels: Sequence[str] | None = None,
    quantity: str = "h",
    k: float = K_BARRIER,
) -> Axes:
    """min_j d_j (``quantity="d"``, eq. (57)) or min_j h_j = d_j + k d_dot_j (``"h"``,
    eq. (58)) against t (Fig. 5), with the safety boundary 0."""
    if quantity not in ("d", "h"):
        raise ValueError(f"quantity must be 'd' or 'h', got {quantity!r}")
    for i, h in enumerate(_runs(runs)):
        if h.distances.shape[1] == 0:
            continue
        y = h.distances.min(axis=1) if quantity == "d" else h.h(k).min(axis=1)
        ax.plot(h.t, y, lw=1.2, label=_label(h, labels, i) or None)
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_ylabel("d (m)" if quantity == "d" else "h (m)")
    ax.set_xlabel("t (s)")
    ax.grid(True, alpha=0.3)
    return ax


def plot_episode(
    history: History | Sequence[History],
    path: Any = None,
    obstacles: Any = None,
    file: str | None = None,
    labels: Sequence[str] | None = None,
    k: float = K_BARRIER,
    title: str | None = None,
) -> Figure:
    """All panels of one or several finished episodes in one figure; saved to ``file`` if
    given (format from its suffix). Returns the figure (Agg canvas, headless)."""
    fig = Figure(figsize=(15, 11), layout="constrained")
    FigureCanvasAgg(fig)
    gs = fig.add_gridspec(5, 3, width_ratios=(1.3, 1.0, 1.0))
    ax_track = fig.add_subplot(gs[:, 0])
    col1 = [fig.add_subplot(gs[i, 1]) for i in range(5)]
    col2 = [fig.add_subplot(gs[i, 2]) for i in range(5)]
    plot_track(ax_track, history, path=path, obstacles=obstacles, labels=labels)
    plot_pose(col1[0:3], history, labels)
    plot_thrusters(col1[3:5], history, labels)
    plot_velocities(col2[0:3], history, labels)
    plot_barrier(col2[3], history, labels, quantity="d")
    plot_barrier(col2[4], history, labels, quantity="h", k=k)
    if len(_runs(history)) > 1 or labels is not None:
        col2[3].legend(fontsize=7)
    if title:
        fig.suptitle(title)
    if file is not None:
        fig.savefig(file, dpi=90)
    return fig
