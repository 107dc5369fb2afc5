"""``ASVFerryVectorEnv``: N ``ASVFerry-v0`` ferries stepped in one compiled call.

Each of the N envs is a full :class:`asv_gym.env.ASVFerryEnv` (its own scenario draw, current,
obstacles and random generator), optionally under a :class:`safety_filter.shield.Shield`;
env i is reset with seed ``seed + i``, as :class:`gymnasium.vector.SyncVectorEnv` seeds. A
reset is the single env's Python reset (scenario draw, path projection, filter set-up). A
``step`` runs every env's decision of ``action_repeat`` physics substeps in one compiled call
(:mod:`asv_gym.vector_kernel`), with the shield on every substep when ``barrier`` is given:
the single env's compiled decision loop (:mod:`safety_filter.repeat`) on each env's records.
A substep that loop hands to Python (a fallback linear program too large for the kernel, a
QP solved while the nominal was safe) is finished by that env's Shield exactly as
``Shield.substep`` would, and the compiled loop resumes.

The results are those of N single envs ``ActionRepeat(Shield(env, barrier=...), k)`` (or
``ActionRepeat(env, k)`` unshielded) stepped one by one with the same seeds and actions: the
same trajectories, rewards, terminations, truncations and infos, batched the Gymnasium 1.x
way (``info[key]`` an array over the envs and ``info["_" + key]`` the mask of the envs that
reported it, as :meth:`gymnasium.vector.VectorEnv._add_info` merges them; ``info["shield"]``
the shield's report of each env's last substep, a dict of such arrays; built from the batch
arrays by :mod:`asv_gym.vector_info`).

Autoreset: ``metadata["autoreset_mode"]`` is the mode given (default
:attr:`gymnasium.vector.AutoresetMode.NEXT_STEP`: an env that terminated or truncated is
reset by the next ``step``, which ignores its action and returns its reset observation, zero
reward and its reset info); ``SAME_STEP`` resets it in the same ``step`` (the final
observation and info in ``info["final_obs"]`` / ``info["final_info"]``); ``DISABLED`` leaves
it to ``reset(options={"reset_mask": mask})``, stepping it raises
:class:`~asv_gym.errors.EpisodeOverError`.

The force and residual action layers are vector wrappers over this env
(:mod:`asv_gym.vector_actions`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any, ClassVar

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
from numba.typed import List

from asv_gym.env import ASVFerryEnv
from asv_gym.errors import ActionError, ConfigError, EpisodeOverError
from asv_gym.vector_info import (
    REASONS,
    TIME_LIMIT_CODE,
    all_reported,
    inactive_report_columns,
    interleave,
    put_report,
    select,
)
from asv_gym.vector_kernel import (
    RES_CODE,
    RES_SIZE,
    RES_STOP,
    RES_SUBSTEPS,
    RES_TERMINATION,
    BatchRows,
    Gathered,
    ShieldRows,
    new_batch,
    plain_batch,
    shield_batch,
)
from safety_filter.core import COUNTERS
from safety_filter.repeat import (
    C_MAX_STEPS,
    C_N_STEPS,
    C_STEP,
    STOP_DONE,
    STOP_SHIELD,
    T_COLLISION,
    T_COST,
    T_DMIN,
    T_REWARD,
    T_STEPS,
    T_SUBSTEPS,
    new_tally,
)
from safety_filter.shield import Shield
from safety_filter.solution import STATUS_INACTIVE
from safety_filter.solve import CODE_INACTIVE

__all__ = ["MAX_ACTION_REPEAT", "ASVFerryVectorEnv"]

#: the tally's columns of one decision (ActionRepeat's sums), cleared every step; the others
#: (SafetyInfo's episode statistics, safety_filter.repeat T_STEPS...) carry over
_DECISION = slice(0, T_STEPS)

#: The largest ``action_repeat`` (physics substeps per decision), as train.envs bounds it.
MAX_ACTION_REPEAT = 10_000


def _int_arg(name: str, value: object, lo: int, hi: int) -> int:
    """An int in [lo, hi] (not a bool), else ConfigError naming it."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not lo <= value <= hi:
        raise ConfigError(f"{name} must be an int in [{lo}, {hi}], got {value!r}")
    return int(value)


def _autoreset_mode(value: object) -> AutoresetMode:
    try:
        return AutoresetMode(value)
    except ValueError:
        raise ConfigError(
            f"autoreset_mode must be one of {[m.value for m in AutoresetMode]}, got {value!r}"
        ) from None


class ASVFerryVectorEnv(VectorEnv):
    """``num_envs`` ASVFerry envs stepped in one compiled call (see the module docstring).

    ``barrier`` names the shield on every physics substep (a
    :func:`safety_filter.named.barrier_config` name such as ``"paper"``, ``"full"`` or
    ``"full+lag"``; None: no shield), ``shield_kwargs`` are the Shield's other arguments
    (``cbf``, ``robust``, ``params``, ``info_key``; instead of ``barrier``, ``robust``/``cbf``
    set a custom barrier); the filter must have a compiled step (the native DAQP backend, a
    robust term with a compiled margin), else ConfigError. ``action_repeat`` is the number k
    of physics substeps per decision (``ActionRepeat(..., k)``). The remaining keyword
    arguments are :class:`~asv_gym.env.ASVFerryEnv`'s (``scenario``, ``randomization``,
    ``duration``, ...), the same for every env; ``render_mode`` must be None.

    ``base_envs`` are the N ASVFerryEnv (read their state, never step them), ``shields`` their
    Shields (empty unshielded).
    """

    metadata: ClassVar[dict[str, Any]] = {
        "autoreset_mode": AutoresetMode.NEXT_STEP,
        "render_modes": [],
    }

    def __init__(
        self,
        num_envs: int,
        *,
        barrier: str | None = None,
        action_repeat: int = 1,
        shield_kwargs: Mapping[str, Any] | None = None,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        **env_kwargs: Any,
    ) -> None:
        self.num_envs = _int_arg("num_envs", num_envs, 1, 1 << 20)
        self.action_repeat = _int_arg("action_repeat", action_repeat, 1, MAX_ACTION_REPEAT)
        self.autoreset_mode = _autoreset_mode(autoreset_mode)
        if env_kwargs.get("render_mode") is not None:
            raise ConfigError(
                f"ASVFerryVectorEnv does not render: render_mode must be None, got "
                f"{env_kwargs['render_mode']!r}"
            )
        if shield_kwargs is None:
            shield_kwargs = {}
        elif not isinstance(shield_kwargs, Mapping):
            raise ConfigError(f"shield_kwargs must be a mapping or None, got {shield_kwargs!r}")
        self.metadata = {**type(self).metadata, "autoreset_mode": self.autoreset_mode}
        n = self.num_envs
        self.base_envs: tuple[ASVFerryEnv, ...] = tuple(ASVFerryEnv(**env_kwargs) for _ in range(n))
        shielded = barrier is not None or bool(shield_kwargs)
        self.shields: tuple[Shield, ...] = (
            tuple(Shield(b, barrier=barrier, **shield_kwargs) for b in self.base_envs)
            if shielded
            else ()
        )
        for sh in self.shields:
            if sh.filter.core is None:
                raise ConfigError(
                    f"the vector env needs the shield's compiled step; barrier {barrier!r} with "
                    f"{dict(shield_kwargs)!r} has none (another solver than DAQP, or a robust "
                    "term without a compiled margin): use gymnasium.vector.SyncVectorEnv"
                )
        self._stacks = self.shields if shielded else self.base_envs
        self.info_key = self.shields[0].info_key if shielded else "shield"
        b0 = self.base_envs[0]
        self.dt: float = b0.dt
        self.single_observation_space = b0.observation_space
        self.single_action_space = b0.action_space
        self.observation_space = batch_space(self.single_observation_space, n)
        self.action_space = batch_space(self.single_action_space, n)
        self.render_mode = None
        self.spec = None
        self.closed = False

        self._envs = List([b.core for b in self.base_envs])
        self._filts = List([sh.filter.core for sh in self.shields]) if shielded else None
        self._run = np.zeros(n, dtype=np.int64)
        self._gather = np.zeros(n, dtype=np.bool_)
        self._res = np.zeros((n, RES_SIZE), dtype=np.int64)
        self._clocks = np.zeros((n, 4), dtype=np.int64)
        self._clocks[:, C_MAX_STEPS] = 1 << 62  # no TimeLimit: the env's own limit only
        self._tally0 = new_tally()
        self._tallies = np.tile(self._tally0, (n, 1))
        self._obs = np.zeros((n, *self.single_observation_space.shape), dtype=np.float32)
        self._s = np.zeros((n, b0.s.shape[0]))
        self._hull = np.zeros(n)
        self._eta_d = np.zeros((n, 3, 3))
        self._a, self._cmd, self._act = (np.zeros((n, 4)) for _ in range(3))
        self._counts = np.zeros((n, len(COUNTERS)), dtype=np.int64)
        self._pens = np.zeros(n)
        self._acts = np.zeros((n, 4))
        self._autoreset_envs = np.zeros(n, dtype=np.bool_)
        #: the intervention penalty's weight of the decision loop (safety_filter.repeat; 0:
        #: none, the rewards are the env's) and whether the infos carry the shield's report;
        #: a layer above (train.vec_env) sets them
        self._lam = 0.0
        self.shield_report = True
        self._rows = BatchRows(self._acts, self._clocks, self._tallies, self._res)
        self._layout()
        for i in range(n):
            self._bind(i)
        self._gather_rows(np.ones(n, dtype=np.bool_))

    # ------------------------------------------------------------------ the batch's rows
    @property
    def states(self) -> np.ndarray:
        """(N, 13) each env's plant state s (layout in :mod:`asv_gym.state`) after the last
        step or reset: the batch's own array, read it, never write it."""
        return self._s

    @property
    def references(self) -> np.ndarray:
        """(N, 3, 3) each env's reference rows eta_d, eta_d_dot, eta_d_ddot after the last
        step or reset (the batch's own array, read only)."""
        return self._eta_d

    @property
    def step_counts(self) -> np.ndarray:
        """(N,) int64 each env's step count after the last step or reset (its time t is
        this times dt; the batch's own array, read only)."""
        return self._clocks[:, C_STEP]

    # ------------------------------------------------------------------ batch plumbing
    def _layout(self) -> None:
        """The batch arrays of the per-obstacle quantities: (N, n) when every env has n
        obstacles, else (N, 0) and the rows are gathered in Python (object arrays); and the
        kernels' record of all batch arrays (built here, once per layout)."""
        counts = {b.obstacles.shape[0] for b in self.base_envs}
        self._n_obs = counts.pop() if len(counts) == 1 else -1
        width = max(self._n_obs, 0)
        n = self.num_envs
        self._dist = np.zeros((n, width))
        self._h = np.zeros((n, width))
        self._binding = np.zeros((n, width), dtype=np.int64)
        out = Gathered(self._obs, self._s, self._eta_d, self._dist, self._hull)
        shield = (
            ShieldRows(self._a, self._cmd, self._act, self._pens, self._h, self._binding,
                       self._counts)
            if self.shields
            else None
        )  # fmt: skip
        self._batch = new_batch(self._envs, self._filts, self._rows, out, shield)

    def _bind(self, i: int) -> None:
        """Point row i at env i's records (after its construction or a reset)."""
        b = self.base_envs[i]
        self._envs[i] = b.core
        if self.shields:
            self._filts[i] = self.shields[i].filter.core
        c = self._clocks[i]
        c[C_STEP], c[C_N_STEPS] = b.step_count, b.episode_steps

    def _kernel(self, run: np.ndarray, gather: np.ndarray) -> None:
        """The one compiled call: env i runs run[i] substeps; rows in gather are copied."""
        if self.shields:
            shield_batch(self._batch, run, gather, self._lam)
        else:
            plain_batch(self._batch, run, gather)

    def _gather_rows(self, mask: np.ndarray) -> None:
        self._run[:] = 0
        self._kernel(self._run, mask)

    # ------------------------------------------------------------------ reset
    def reset(
        self,
        *,
        seed: int | Sequence[int | None] | None = None,
        options: dict[str, Any] | None = None,
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset every env (or those of ``options["reset_mask"]``), env i with seed
        ``seed + i`` (an int), ``seed[i]`` (a list) or None; ``options`` are the single env's
        reset options, the same for every env."""
        n = self.num_envs
        if seed is None:
            seeds: list[int | None] = [None] * n
        elif isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            seeds = [int(seed) + i for i in range(n)]
        elif isinstance(seed, Sequence) and not isinstance(seed, str) and len(seed) == n:
            seeds = list(seed)
        else:
            raise ConfigError(f"seed must be None, an int or a list of {n} seeds, got {seed!r}")
        mask = np.ones(n, dtype=np.bool_)
        if options is not None and "reset_mask" in options:
            options = dict(options)
            mask = options.pop("reset_mask")
            if (
                not (isinstance(mask, np.ndarray) and mask.shape == (n,) and mask.dtype == np.bool_)
                or not mask.any()
            ):
                raise ConfigError(
                    f"options['reset_mask'] must be a bool array of shape ({n},) with a True "
                    f"entry, got {mask!r}"
                )
        infos: dict[str, Any] = {}
        for i in np.flatnonzero(mask):
            _, info = self._reset_env(int(i), seeds[i], options)
            infos = self._add_info(infos, info, int(i))
        self._autoreset_envs[mask] = False
        self._after_resets(mask)
        return self._obs.copy(), infos

    def _reset_env(
        self, i: int, seed: int | None, options: dict[str, Any] | None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        out = self._stacks[i].reset(seed=seed, options=options)
        self._bind(i)
        return out

    def _after_resets(self, mask: np.ndarray) -> None:
        n_obs = {b.obstacles.shape[0] for b in self.base_envs}
        if n_obs != {self._n_obs}:
            self._layout()
            mask = np.ones(self.num_envs, dtype=np.bool_)
        self._gather_rows(mask)

    # ------------------------------------------------------------------ step
    def _check_actions(self, actions: object) -> None:
        """The batch of actions (N, 4) of real finite numbers into self._acts, else
        ActionError naming the shape or the env."""
        n = self.num_envs
        if type(actions) is np.ndarray and actions.dtype.kind == "f":
            a = actions
        else:
            try:
                a = np.asarray(actions)
            except (TypeError, ValueError):
                a = None
            if a is None or a.dtype.kind not in "iuf":
                raise ActionError(
                    f"actions must be a real array of shape ({n}, 4), got {actions!r}"
                )
        if a.shape != (n, 4):
            raise ActionError(f"actions must have shape ({n}, 4), got shape {a.shape}")
        self._acts[:] = a
        if not np.isfinite(self._acts).all():
            i = int(np.flatnonzero(~np.isfinite(self._acts).all(axis=1))[0])
            raise ActionError(
                f"action of env {i} must be finite with shape (4,), got {a[i].tolist()}"
            )

    def step(
        self, actions: Any
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        self._check_actions(actions)
        k = self.action_repeat
        auto = self._autoreset_envs
        mode = self.autoreset_mode
        reset_infos: dict[int, dict[str, Any]] = {}
        if auto.any():
            if mode == AutoresetMode.NEXT_STEP:
                for i in np.flatnonzero(auto):
                    reset_infos[int(i)] = self._reset_env(int(i), None, None)[1]
                self._after_resets(auto.copy())
            elif mode == AutoresetMode.DISABLED:
                i = int(np.flatnonzero(auto)[0])
                raise EpisodeOverError(
                    f"step() of env {i} after its episode ended (autoreset disabled); reset it "
                    "with reset(options={'reset_mask': mask}) first"
                )
        stepped = ~auto
        run = self._run
        run[:] = k
        run[auto] = 0
        self._tallies[:, _DECISION] = self._tally0[_DECISION]
        self._gather[:] = True
        self._kernel(run, self._gather)
        py_infos = self._sync(stepped)
        obs, rewards, terminated, truncated, infos = self._results(stepped, py_infos, reset_infos)
        if mode == AutoresetMode.SAME_STEP:
            done = terminated | truncated
            if done.any():
                infos = self._same_step_reset(done, obs, infos)
                obs = self._obs.copy()
            self._autoreset_envs[:] = False
        else:
            self._autoreset_envs = terminated | truncated
        return obs, rewards, terminated, truncated, infos

    def _sync(self, stepped: np.ndarray) -> dict[int, dict[str, Any]]:
        """Account the substeps the kernel ran in each env's Python state (step count, the
        filter's decision) and finish in Python what it handed back; returns the infos of
        the decisions whose last substep ran in Python."""
        rows = self._res.tolist()
        py: dict[int, dict[str, Any]] = {}
        self._applied: dict[int, np.ndarray] = {}
        shields = self.shields
        for i in np.flatnonzero(stepped).tolist():
            row = rows[i]
            k, stop, code = row[RES_SUBSTEPS], row[RES_STOP], row[RES_CODE]
            if k:
                self._account(i, k, stop, code)
            if stop != STOP_DONE:
                info = self._finish_python(i, int(k))
                if info is not None:
                    py[i] = info
            elif shields and code != CODE_INACTIVE:
                f = shields[i].filter
                self._applied[i] = f.note(self.base_envs[i].s, self._cmd[i].copy(), code)
        return py

    def _python_substep(self, i: int, info: dict[str, Any]) -> float:
        """A substep of env i finished in Python (its info): the hook of a layer that keeps
        the tally's episode statistics (train.vec_env); returns the substep's intervention
        penalty, subtracted from its reward. Here: nothing, 0."""
        return 0.0

    def _account(self, i: int, k: int, stop: int, code: int) -> None:
        """Env i's Python state after k kernel substeps, as FusedChain.run sets it."""
        self.base_envs[i].count_steps(int(k))
        if self.shields and not (stop == STOP_DONE and code != CODE_INACTIVE):
            self.shields[i].filter.note_inactive()

    def _finish_python(self, i: int, done: int) -> dict[str, Any] | None:
        """Finish env i's decision after the kernel stopped before a substep: that substep in
        Python (Shield.finish_substep, or the env's step, which raises its error), ActionRepeat's
        sums, then the kernel again for the rest. The info when the last substep ran here."""
        n = self.action_repeat
        base, tally = self.base_envs[i], self._tallies[i]
        res = self._res
        run = np.zeros(self.num_envs, dtype=np.int64)
        one = np.zeros(self.num_envs, dtype=np.bool_)
        one[i] = True
        action = self._acts[i].copy()
        while True:
            if res[i, RES_STOP] == STOP_SHIELD:
                out = self.shields[i].finish_substep(
                    action, int(res[i, RES_CODE]), self._a[i].copy(), self._cmd[i].copy(),
                    self._act[i],
                )  # fmt: skip
            else:
                out = self._stacks[i].step(action)
            _, r, terminated, truncated, info = out
            pen = self._python_substep(i, info)
            self._pens[i] = pen
            # ActionRepeat's sums, as its loop adds them
            tally[T_REWARD] += float(r) - pen
            tally[T_COST] += float(info.get("cost", 0.0))
            tally[T_DMIN] = min(tally[T_DMIN], float(info.get("d_min", math.inf)))
            if bool(info.get("collision", False)):
                tally[T_COLLISION] = 1.0
            tally[T_SUBSTEPS] += 1.0
            done += 1
            self._clocks[i, C_STEP] = base.step_count
            if terminated or truncated or done == n:
                res[i, RES_TERMINATION] = info["termination_code"] if terminated else 0
                run[i] = 0
                self._kernel(run, one)  # gather the row
                return info
            run[i] = n - done
            self._kernel(run, one)
            k, stop, code = res[i, RES_SUBSTEPS], res[i, RES_STOP], res[i, RES_CODE]
            if k:
                self._account(i, k, stop, code)
            done += int(k)
            if stop == STOP_DONE:
                if self.shields and code != CODE_INACTIVE:
                    f = self.shields[i].filter
                    self._applied[i] = f.note(base.s, self._cmd[i].copy(), code)
                return None

    # ------------------------------------------------------------------ results
    def _results(
        self, stepped: np.ndarray, py: dict[int, dict[str, Any]],
        reset_infos: dict[int, dict[str, Any]],
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:  # fmt: skip
        """The batch's step results from the batch arrays (the rows of ``py`` from their
        Python infos, the reset rows from their reset infos)."""
        n = self.num_envs
        tal, clk, res = self._tallies, self._clocks, self._res
        truncated = stepped & (clk[:, C_STEP] >= clk[:, C_N_STEPS])
        code = np.where(stepped, res[:, RES_TERMINATION], 0)
        terminated = code > 0
        rewards = np.where(stepped, tal[:, T_REWARD], 0.0)
        code = np.where((code == 0) & truncated, TIME_LIMIT_CODE, code)
        ragged = self._n_obs < 0
        if ragged:
            dist = np.empty(n, dtype=object)
            for i, b in enumerate(self.base_envs):
                dist[i] = b._dist.copy()
        else:
            dist = self._dist.copy()
        cols: dict[str, np.ndarray] = {
            "t": clk[:, C_STEP] * self.dt,
            "cost": tal[:, T_COST].copy(),
            "distances": dist,
            "d_min": tal[:, T_DMIN].copy(),
            # the last substep's, as ActionRepeat passes the env's info on
            "hull_clearance": self._hull.copy(),
            "collision": tal[:, T_COLLISION] > 0.0,
            "termination": REASONS[code],
            "termination_code": code,
            "state": self._s.copy(),
            "eta_d": self._eta_d.copy(),
        }
        for i, info in reset_infos.items():
            for key, col in cols.items():
                col[i] = info[key]
        for i, info in py.items():
            for key, col in cols.items():
                if key not in ("cost", "d_min", "collision"):  # ActionRepeat's sums
                    col[i] = info[key]
        cols["substeps"] = tal[:, T_SUBSTEPS].astype(np.int64)
        masks = all_reported(cols, n)
        masks["substeps"] = stepped.copy()
        any_stepped = bool(stepped.any())
        infos = interleave(cols, masks, any_stepped or not reset_infos)
        if self.shields and self.shield_report and any_stepped:
            infos[self.info_key] = self._shield_info(stepped, py, ragged)
            infos["_" + self.info_key] = stepped.copy()
        return self._obs.copy(), rewards, terminated, truncated, infos

    def _shield_info(
        self, stepped: np.ndarray, py: dict[int, dict[str, Any]], ragged: bool
    ) -> dict[str, Any]:
        """The shield's report of each stepped env's last substep as batched arrays: the
        inactive rows from the batch arrays (the report of Shield._inactive_report), the
        others from the Shield's own report."""
        n = self.num_envs
        if ragged:
            h = np.empty(n, dtype=object)
            binding = np.empty(n, dtype=object)
            for i, sh in enumerate(self.shields):
                h[i], binding[i] = sh.filter.buf.h.copy(), sh.filter.buf.binding.copy()
        else:
            h, binding = self._h, self._binding
        cols = inactive_report_columns(stepped, STATUS_INACTIVE, self._cmd, self._a, h,
                                       binding, self._counts, COUNTERS)  # fmt: skip
        reports = dict(py)
        for i, applied in self._applied.items():
            if i not in py:
                reports[i] = {
                    self.info_key: self.shields[i].substep_report(
                        int(self._res[i, RES_CODE]), self._a[i].copy(), self._cmd[i].copy(),
                        applied, self._act[i],
                    )
                }  # fmt: skip
        for i, info in reports.items():
            put_report(cols, i, info[self.info_key])
        out = interleave(cols, {key: stepped.copy() for key in cols}, True)
        cnt = cols["counters"]
        out["counters"] = interleave(cnt, {k: stepped.copy() for k in cnt}, True)
        return out

    def _same_step_reset(
        self, done: np.ndarray, final_obs: np.ndarray, infos: dict[str, Any]
    ) -> dict[str, Any]:
        """SAME_STEP autoreset: reset the done envs now; their final observation and info go
        to ``final_obs`` / ``final_info``, their reset info replaces their step info."""
        n = self.num_envs
        fobs = np.full(n, None, dtype=object)
        for i in np.flatnonzero(done):
            fobs[i] = final_obs[i]
        final_info = select(infos, done, False)
        kept = select(infos, ~done, True)
        for i in np.flatnonzero(done):
            _, info = self._reset_env(int(i), None, None)
            kept = self._add_info(kept, info, int(i))
        self._after_resets(done)
        kept["final_obs"], kept["_final_obs"] = fobs, done.copy()
        kept["final_info"], kept["_final_info"] = final_info, done.copy()
        return kept

    # ------------------------------------------------------------------ the rest
    def close_extras(self, **kwargs: Any) -> None:
        for e in self._stacks:
            e.close()

    def __repr__(self) -> str:
        shield = self.shields[0].filter.robust if self.shields else None
        return (
            f"ASVFerryVectorEnv(num_envs={self.num_envs}, action_repeat={self.action_repeat}, "
            f"shield={shield!r}, autoreset_mode={self.autoreset_mode.value!r})"
        )
