"""The env benchmark's physics replays (``cdslm-gym bench env``): what they time is the
rollout's own physics, and threads replaying at once each step their own data. Rates are
returned, never asserted (timings are noise here)."""

from __future__ import annotations

import numpy as np
import pytest

from cdslm_gym.tools.benchmarks import env as bench


@pytest.mark.parametrize("env_id", ["cdslm_gym/TipFollow-v0", "cdslm_gym/TipFollow-v1"])
def test_physics_share_replays_the_rollouts_physics(env_id):
    # physics_share raises where a replayed step does not land on the rollout's next state
    physics, total = bench.physics_share(env_id, {"backend": "mujoco"}, 12)
    assert np.isfinite(physics) and np.isfinite(total) and total > 0


def test_thread_scaling_threads_step_their_own_data():
    rates = bench.thread_scaling("cdslm_gym/TipFollow-v0", {"backend": "mujoco"}, 12, 2,
                                 rounds=2)
    assert len(rates) == 2 and all(one > 0 and many > 0 for one, many in rates)


def test_replay_ends_on_the_recorded_next_state():
    import mujoco

    m, n_sub, starts, ctrls, after_reset, _ = bench._recorded_rollout(
        "cdslm_gym/TipFollow-v0", {"backend": "mujoco"}, 6)
    assert not any(after_reset[:5])
    end = np.empty_like(starts[0])
    bench._replay(m, n_sub, starts[:5], ctrls[:5], out=end)
    # the fifth step replayed from its recorded start lands on the sixth recorded start
    assert np.array_equal(end, starts[5])
    bench._replay(m, n_sub, starts[:5], ctrls[:5], step=False, out=end)
    assert np.array_equal(end, starts[4])  # setting alone: the last start, unstepped
    assert mujoco.mj_stateSize(m, mujoco.mjtState.mjSTATE_FULLPHYSICS) == end.size
