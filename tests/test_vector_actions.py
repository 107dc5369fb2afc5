"""The batched action layers of the vector env: bad actions, and the law's integral states.

Their equivalence with the single layers, step for step, is in tests/test_vector.py
(``test_action_layers_match``); here the batch's own rules.
"""

from __future__ import annotations

import numpy as np
import pytest

from asv_gym.errors import ActionError
from asv_gym.residual import TrackingLaw
from asv_gym.vector import ASVFerryVectorEnv
from asv_gym.vector_actions import VectorForceActions, VectorResidualActions


@pytest.mark.parametrize("layer", [VectorForceActions, VectorResidualActions])
def test_bad_actions_raise_action_error_naming_the_env(layer: type) -> None:
    """A non-finite row names its env; a wrong shape or non-numbers name what was expected."""
    env = layer(ASVFerryVectorEnv(3, action_repeat=2))
    env.reset(seed=0)
    a = np.zeros((3, 3))
    a[1, 2] = np.nan
    with pytest.raises(ActionError, match="env 1"):
        env.step(a)
    with pytest.raises(ActionError, match=r"shape \(3, 3\)"):
        env.step(np.zeros((3, 4)))
    with pytest.raises(ActionError, match="real numbers"):
        env.step([["a", "b", "c"]] * 3)


def test_integral_states_step_per_env_and_reset_when_time_goes_back() -> None:
    """z (N, 3) is each env's own TrackingLaw state: the batch's row i after k decisions is
    what a TrackingLaw stepped at env i's states has; a reset of the env zeroes its row."""
    vec = ASVFerryVectorEnv(2, action_repeat=5)
    env = VectorResidualActions(vec)
    env.reset(seed=3)
    laws = [TrackingLaw(b.vessel, None, env.law.T) for b in vec.base_envs]
    rng = np.random.default_rng(0)
    for _ in range(6):
        a = rng.uniform(-1.0, 1.0, (2, 3))
        for i, law in enumerate(laws):
            b = vec.base_envs[i]
            law.residual(b.s, b.eta_d, a[i] * env.tau_max, env.tau_max)
        env.step(a)
    assert np.all(env.z != 0.0)
    np.testing.assert_array_equal(env.z, np.stack([law.z for law in laws]))
    env.reset(seed=4, options={"reset_mask": np.array([False, True])})
    fresh = TrackingLaw(vec.base_envs[1].vessel, None, env.law.T)
    for i, law in enumerate((laws[0], fresh)):
        b = vec.base_envs[i]
        law.residual(b.s, b.eta_d, np.zeros(3), env.tau_max)
    env.step(np.zeros((2, 3)))
    np.testing.assert_array_equal(env.z[0], laws[0].z)
    np.testing.assert_array_equal(env.z[1], fresh.z)
    assert not np.array_equal(fresh.z, laws[0].z)
