"""mjcbf.integrations.gymnasium: Reacher-v5 and Pusher-v5 driven to full stretch keep
sigma_min >= sqrt(eps) at every physics substep with the wrapper, and fall below 0.01 without;
the wrapper reads the environment's model, works under SyncVectorEnv and fills info."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")
pytest.importorskip("gymnasium.envs.mujoco")

from mjcbf.exceptions import ModelError  # noqa: E402
from mjcbf.integrations.gymnasium import SingularityFilter  # noqa: E402

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "gymnasium_stretch.py"


@pytest.fixture(scope="module")
def example():
    spec = importlib.util.spec_from_file_location("gymnasium_stretch", EXAMPLE)
    module = importlib.util.module_from_spec(spec)
    sys.modules["gymnasium_stretch"] = module
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize(("name", "episodes"), [("Reacher-v5", 4), ("Pusher-v5", 2)])
def test_stretching_policy_with_and_without_the_filter(example, name, episodes) -> None:
    # (examples/gymnasium_stretch.py --measure 100 gives the acceptance numbers)
    for seed in range(episodes):
        plain = example.episode(name, seed, filtered=False)
        safe = example.episode(name, seed, filtered=True)
        assert plain["sigma_min"] < 0.01
        assert safe["sigma_min"] >= np.sqrt(safe["eps"]), (seed, safe["sigma_min"])
        assert safe["inside"] and safe["relaxed"] == 0 and safe["acted"] > 0


def test_wrapper_reads_the_environment_and_reports_in_info() -> None:
    env = SingularityFilter(gym.make("Reacher-v5"), check_substeps=True)
    base = env.unwrapped
    assert env.model is base.model and env.data is base.data
    assert env.frame_skip == base.frame_skip == 2
    np.testing.assert_allclose(env.dynamics.B[:2], np.diag(base.model.actuator_gear[:, 0]))
    np.testing.assert_allclose(env.torque_filter.input_upper, [1.0, 1.0])
    obs, info = env.reset(seed=3)
    assert info["reset_moved"]  # Reacher starts within 0.1 rad of full stretch
    assert info["sigma_min"] ** 2 >= env.eps
    np.testing.assert_allclose(obs[:2], np.cos(base.data.qpos[:2]))  # observed again
    obs, reward, terminated, truncated, info = env.step(np.array([0.0, 1.0], dtype=np.float32))
    assert {"sigma_min", "h", "filter_acted", "filter_status", "sigma_min_substeps"} <= set(info)
    assert info["h"].shape == (2,) and np.all(np.diff(info["h"]) >= 0)
    np.testing.assert_allclose(info["h"][0] + env.eps, info["sigma_min"] ** 2, rtol=1e-9)
    # the replayed substeps end where the environment's own step did
    np.testing.assert_allclose(env._replayed_qpos, base.data.qpos, atol=1e-12)
    assert info["filtered_action"].dtype == env.action_space.dtype


def test_any_mujoco_env_needs_a_task_point() -> None:
    with pytest.raises(ModelError, match="give the task point"):
        SingularityFilter(gym.make("HalfCheetah-v5"))
    # given one, an arm on another environment's model: Pusher's by site-less body
    env = SingularityFilter(gym.make("Pusher-v5"), body="r_wrist_roll_link", eps=1e-4)
    assert env.arm.n_task == 3 and env.dynamics.n_input == 7


def test_under_sync_vector_env() -> None:
    envs = gym.vector.SyncVectorEnv(
        [lambda: SingularityFilter(gym.make("Reacher-v5")) for _ in range(2)]
    )
    envs.reset(seed=[0, 1])
    for _ in range(5):
        action = np.tile(np.array([0.5, 1.0], dtype=np.float32), (2, 1))
        _, _, _, _, info = envs.step(action)
    assert info["sigma_min"].shape == (2,)
    assert np.all(info["sigma_min"] >= 0.02)
    assert info["filter_acted"].dtype == bool
    envs.close()


def test_speed_rows_hold_the_joint_speeds() -> None:
    env = SingularityFilter(gym.make("Reacher-v5"), speed_limit=4.0)
    plain = gym.make("Reacher-v5")
    fastest, fastest_plain = 0.0, 0.0
    for e, seed in ((env, 0), (plain, 0)):
        e.reset(seed=seed)
        e.action_space.seed(seed)
        for _ in range(50):
            e.step(np.ones(2, dtype=np.float32))
            speed = float(np.abs(e.unwrapped.data.qvel[:2]).max())
            if e is env:
                fastest = max(fastest, speed)
            else:
                fastest_plain = max(fastest_plain, speed)
    assert fastest_plain > 8.0  # full torque spins the arm up
    assert fastest <= 4.0 + 1e-6
    assert "qdot1_upper" in env.torque_filter.labels
