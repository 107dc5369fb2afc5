"""Rendering of ``ASVFerry-v0`` with matplotlib only (Agg canvas; no OpenGL, headless).

A North-East view centred on the ferry (East to the right, North up): the hull outline and
its heading, both thrusters with their force vectors (length proportional to mu / mu_max), the
path and the reference point p_d, the obstacles, an arrow for the current, and a text box with
t and d_min. ``rgb_array`` frames are uint8 (H, W, 3). In ``human`` mode the same figure is
shown in a matplotlib window when an interactive backend is available; otherwise it is drawn
off-screen and nothing is shown (no error).
"""

from __future__ import annotations

import logging
import math
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Circle as CirclePatch
from matplotlib.patches import FancyArrow, Polygon

from asv_gym.obstacles import distances
from asv_gym.params import ThrusterParams, VesselParams
from asv_gym.state import PSI, X_N, Y_E

__all__ = ["Renderer", "hull_outline"]

logger = logging.getLogger(__name__)

_NON_INTERACTIVE = {"agg", "cairo", "pdf", "pgf", "ps", "svg", "template"}


def hull_outline(length: float, beam: float) -> np.ndarray:
    """(6, 2) body-frame (x forward, y starboard) outline of a double-ended hull (m)."""
    h, b, c = 0.5 * length, 0.5 * beam, 0.12 * length
    return np.array([[h, 0.0], [h - c, b], [-h + c, b], [-h, 0.0], [-h + c, -b], [h - c, -b]])


def _to_ne(x_n: np.ndarray, y_e: np.ndarray) -> np.ndarray:
    """NED (x_N, y_E) -> plot coordinates (East, North)."""
    return np.column_stack([y_e, x_n])


class Renderer:
    """Draws an :class:`~asv_gym.env.ASVFerryEnv` (reads its typed state only)."""

    def __init__(
        self,
        vessel: VesselParams,
        thrusters: ThrusterParams,
        *,
        human: bool = False,
        size_px: tuple[int, int] = (480, 480),
        half_width: float = 30.0,  # m, half the side of the view
    ) -> None:
        self.vessel = vessel
        self.thrusters = thrusters
        self.half_width = half_width
        self._hull = hull_outline(vessel.length, vessel.beam)
        self._interactive = False
        dpi = 80
        figsize = (size_px[0] / dpi, size_px[1] / dpi)
        if human:
            import matplotlib.pyplot as plt

            if plt.get_backend().lower() not in _NON_INTERACTIVE:
                self._plt = plt
                self.fig = plt.figure(figsize=figsize, dpi=dpi)
                self._interactive = True
                plt.ion()
            else:
                logger.info("no interactive matplotlib backend: human rendering is off-screen")
        if not self._interactive:
            self.fig = Figure(figsize=figsize, dpi=dpi)
            FigureCanvasAgg(self.fig)
        self.ax = self.fig.add_axes((0.1, 0.08, 0.87, 0.87))
        self.ax.set_aspect("equal")
        self.ax.set_xlabel("East (m)")
        self.ax.set_ylabel("North (m)")
        self.ax.grid(True, alpha=0.3)
        (self._path_line,) = self.ax.plot([], [], "k--", lw=1.0, label="path")
        (self._ref_pt,) = self.ax.plot([], [], "o", color="tab:green", ms=6, label="p_d")
        (self._track,) = self.ax.plot([], [], "-", color="tab:blue", lw=0.8, alpha=0.6)
        self._hull_patch = Polygon(self._hull, closed=True, fc="tab:orange", ec="k", lw=1.0)
        self.ax.add_patch(self._hull_patch)
        (self._heading,) = self.ax.plot([], [], "-", color="k", lw=1.5)
        self._thr_arrows: list[FancyArrow] = []
        self._obstacle_patches: list[CirclePatch] = []
        self._current_arrow: FancyArrow | None = None
        self._text = self.ax.text(
            0.02, 0.02, "", transform=self.ax.transAxes, fontsize=9, va="bottom",
            bbox={"boxstyle": "round", "fc": "white", "alpha": 0.8},
        )  # fmt: skip
        self._scenario_id: int | None = None
        self._trail: list[tuple[float, float]] = []

    def _set_scenario(self, env: Any) -> None:
        sc = env.scenario
        pts = sc.path.sample(300)
        self._path_line.set_data(pts[:, 1], pts[:, 0])
        for p in self._obstacle_patches:
            p.remove()
        self._obstacle_patches = []
        for x, y, r in env.obstacles:
            patch = CirclePatch((y, x), r, fc="tab:red", ec="darkred", alpha=0.35)
            self.ax.add_patch(patch)
            self._obstacle_patches.append(patch)
        if self._current_arrow is not None:
            self._current_arrow.remove()
        # current arrow in axes coordinates (top-left corner); East = sin, North = cos
        L = 0.08 * min(sc.U_c, 2.0)
        self._current_arrow = FancyArrow(
            0.12, 0.88, L * math.sin(sc.beta_c), L * math.cos(sc.beta_c),
            width=0.008, head_width=0.03, head_length=0.02, length_includes_head=False,
            transform=self.ax.transAxes, color="tab:cyan",
        )  # fmt: skip
        self.ax.add_patch(self._current_arrow)
        self._current_label = getattr(self, "_current_label", None)
        if self._current_label is None:
            self._current_label = self.ax.text(
                0.02, 0.95, "", transform=self.ax.transAxes, fontsize=8, color="tab:cyan"
            )
        self._current_label.set_text(
            f"current {sc.U_c:.2f} m/s @ {math.degrees(sc.beta_c):.0f} deg"
        )
        self._scenario_id = id(sc)
        self._trail = []

    def draw(self, env: Any) -> np.ndarray:
        """Draw the env's current state; return the frame as uint8 (H, W, 3)."""
        if self._scenario_id != id(env.scenario) or env.step_count == 0:
            self._set_scenario(env)
        s = env.s
        x, y, psi = float(s[X_N]), float(s[Y_E]), float(s[PSI])
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(psi)):
            x, y, psi = self._trail[-1] + (0.0,) if self._trail else (0.0, 0.0, 0.0)
        c, sn = math.cos(psi), math.sin(psi)
        Rm = np.array([[c, -sn], [sn, c]])
        hull = self._hull @ Rm.T + (x, y)
        self._hull_patch.set_xy(_to_ne(hull[:, 0], hull[:, 1]))
        nose = 0.5 * self.vessel.length + 3.0
        self._heading.set_data([y, y + nose * sn], [x, x + nose * c])
        for a in self._thr_arrows:
            a.remove()
        self._thr_arrows = []
        thr = self.thrusters
        for i in range(2):
            bx, by = thr.l_x[i], thr.l_y[i]
            px, py = x + c * bx - sn * by, y + sn * bx + c * by
            mu, al = float(s[6 + i]), float(s[8 + i])
            if not (math.isfinite(mu) and math.isfinite(al)):
                continue
            ang = psi + al
            L = 6.0 * mu / thr.mu_max
            arrow = FancyArrow(
                py, px, L * math.sin(ang), L * math.cos(ang), width=0.25, head_width=0.9,
                head_length=0.8, length_includes_head=True, color="tab:purple",
            )  # fmt: skip
            self.ax.add_patch(arrow)
            self._thr_arrows.append(arrow)
        self._ref_pt.set_data([env.eta_d[0, 1]], [env.eta_d[0, 0]])
        self._trail.append((x, y))
        tr = np.array(self._trail[-2000:])
        self._track.set_data(tr[:, 1], tr[:, 0])
        hw = self.half_width
        self.ax.set_xlim(y - hw, y + hw)
        self.ax.set_ylim(x - hw, x + hw)
        d = distances(env.obstacles, np.array([x, y]))
        d_min = float(d.min()) if d.size else math.inf
        self._text.set_text(f"t = {env.t:7.2f} s\nd_min = {d_min:7.2f} m")
        self.fig.canvas.draw()
        if not hasattr(self.fig.canvas, "buffer_rgba"):
            return np.zeros((1, 1, 3), dtype=np.uint8)
        return np.asarray(self.fig.canvas.buffer_rgba())[..., :3].copy()

    def show(self) -> None:
        """Flush the window in human mode (no-op off-screen)."""
        if self._interactive:
            self.fig.canvas.flush_events()
            self._plt.pause(0.001)

    def close(self) -> None:
        if self._interactive:
            self._plt.close(self.fig)
        self._interactive = False
