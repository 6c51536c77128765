"""Gymnasium / PettingZoo environments and the reference policies."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from gymnasium.vector import AutoresetMode
from pettingzoo.test import parallel_api_test

import swarmcover as sc
from swarmcover.envs import CoverageEnv, CoverageParallelEnv, CoverageVecEnv
from swarmcover.policies import BGF, Lloyd


@pytest.mark.parametrize(
    "options",
    [
        {},
        {"dynamics": "unicycle", "gains": (0.7, 1.3), "patch": (5, 2.0)},
        {"density": "ring:cx=5,cy=5,r=3,sigma2=0.1,peak=1,floor=0.01", "k_neighbours": 2},
    ],
)
def test_check_env_passes(options):
    env = CoverageEnv(num_agents=6, grid=48, seed=1, render_mode="rgb_array", **options)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # "no spec" notes: the env is not registered
        check_env(env, skip_render_check=False)


def test_parallel_api_test_passes():
    env = CoverageParallelEnv(num_agents=5, grid=48, seed=2, max_steps=30)
    parallel_api_test(env, num_cycles=100)
    obs, infos = env.reset(seed=4)
    assert set(obs) == set(env.possible_agents) == {f"agent_{i}" for i in range(5)}
    assert env.state().shape == (5, env.observation_space("agent_0").shape[0])


def test_observation_layout_and_info():
    env = CoverageVecEnv(3, 7, grid=64, seed=5, dynamics="unicycle", k_neighbours=3)
    obs, info = env.reset(seed=5)
    assert obs.shape == (3, 7, 2 + 2 + 2 + 1 + 9) and obs.dtype == np.float32
    assert env.observation_space.contains(obs)
    for key, shape in [("position", (3, 7, 2)), ("centroid", (3, 7, 2)), ("coverage_cost", (3,)),
                       ("heading", (3, 7))]:
        assert info[key].shape == shape and info[f"_{key}"].all()
    np.testing.assert_array_equal(obs[..., 0:2], info["position"].astype(np.float32))
    np.testing.assert_allclose(obs[..., 2], np.cos(info["heading"]), atol=1e-6)
    np.testing.assert_array_equal(obs[..., 4:6], info["centroid"].astype(np.float32))
    np.testing.assert_allclose(obs[..., 6].sum(axis=1), 1.0, rtol=1e-5)
    for b in range(3):
        pairs = env.batch.neighbours(b)
        adj = {k: set() for k in range(7)}
        for k, l in pairs:
            adj[k].add(l)
            adj[l].add(k)
        p = info["position"][b]
        for k in range(7):
            slots = obs[b, k, 7:].reshape(3, 3)
            want = sorted(adj[k], key=lambda l: np.sum((p[l] - p[k]) ** 2))[:3]
            assert slots[:, 2].sum() == len(want)
            for s, l in enumerate(want):
                np.testing.assert_allclose(slots[s, :2], p[l] - p[k], atol=1e-5)
            assert not slots[len(want):].any()


def test_info_equals_a_fresh_engine_on_the_episode_density():
    env = CoverageVecEnv(2, 9, grid=(80, 60), seed=11)
    obs, info = env.reset(seed=11)
    obs, _, _, _, info = env.step(env.action_space.sample())
    for b in range(2):
        eng = sc.Engine(world=(0, 0, 10, 10), grid=(80, 60), backend="cpu")
        res = eng.integrate(env.batch.density(b), info["position"][b])
        np.testing.assert_array_equal(res.centroid, info["centroid"][b])
        h = res.total_cost / (res.total_mass * 100.0)
        assert info["coverage_cost"][b] == pytest.approx(h, rel=1e-12)


def test_lloyd_lowers_the_cost_in_every_env_of_a_batch():
    env = CoverageVecEnv(16, 12, grid=96, seed=0)
    obs, info = env.reset(seed=0)
    start = info["coverage_cost"].copy()
    policy = Lloyd()
    total = np.zeros(16)
    for _ in range(60):
        obs, reward, term, trunc, info = env.step(policy(obs, info))
        total += reward
    assert (info["coverage_cost"] < 0.8 * start).all(), (start, info["coverage_cost"])
    # rewards telescope to the fraction of the initial cost removed
    np.testing.assert_allclose(total, 1 - info["coverage_cost"] / start, rtol=1e-9, atol=1e-12)


def test_bgf_drives_unicycles_and_learns_the_gains():
    env = CoverageVecEnv(4, 5, grid=64, seed=2, dynamics="unicycle", gains=(0.7, 1.3), max_steps=400)
    obs, info = env.reset(seed=2)
    start = info["coverage_cost"].copy()
    policy = BGF(env)
    for _ in range(150):
        obs, reward, term, trunc, info = env.step(policy(obs, info))
    assert (info["coverage_cost"] < start).all()
    err = np.abs(policy.estimates - np.array([1 / 0.7, 1 / 1.3])).max()
    assert err < 0.1, policy.estimates
    with pytest.raises(ValueError, match="unicycle"):
        BGF(CoverageVecEnv(1, 3, grid=32, seed=0))(None, None)


def test_seeds_reproduce_and_batch_equals_single_envs():
    actions = np.random.default_rng(0).uniform(-1, 1, size=(10, 4, 6, 2))
    runs = []
    for seed in (7, 7, 8):
        env = CoverageVecEnv(4, 6, grid=48, seed=seed)
        obs, _ = env.reset(seed=seed)
        seq = [obs]
        for a in actions:
            seq.append(env.step(a)[0])
        runs.append(np.stack(seq))
    np.testing.assert_array_equal(runs[0], runs[1])
    assert not np.array_equal(runs[0], runs[2])
    # environment i of a batch reset with seed s is a single env reset with s + i
    single = CoverageEnv(6, grid=48)
    obs, _ = single.reset(seed=7 + 2)
    seq = [obs] + [single.step(a[2])[0] for a in actions]
    np.testing.assert_array_equal(np.stack(seq), runs[0][:, 2])


def test_next_step_autoreset_per_environment():
    env = CoverageVecEnv(3, 4, grid=32, seed=1, max_steps=3)
    assert env.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    obs, info = env.reset(seed=1)
    # env 1 restarts early: it is two steps behind the others
    zeros = np.zeros((3, 4, 2))
    env.step(zeros)
    obs, info = env.reset(options={"reset_mask": np.array([False, True, False])})
    obs, r, term, trunc, info = env.step(zeros)
    assert trunc.tolist() == [False, False, False]
    obs, r, term, trunc, info = env.step(zeros)
    assert trunc.tolist() == [True, False, True] and not term.any()
    before = info["position"].copy()
    obs, r, term, trunc, info = env.step(np.ones((3, 4, 2)))
    # envs 0 and 2 were reset (new positions, reward 0, flags clear, action ignored); env 1
    # moved by the action and ends its episode now
    assert r[0] == 0.0 and r[2] == 0.0 and trunc.tolist() == [False, True, False]
    assert env.batch.episode_steps().tolist() == [0, 3, 0]
    np.testing.assert_allclose(info["position"][1], np.clip(before[1] + 0.1, 0, 10))
    assert not np.allclose(info["position"][0], np.clip(before[0] + 0.1, 0, 10))


def test_render_returns_the_project_frame():
    env = CoverageEnv(5, grid=64, seed=3, render_mode="rgb_array", render_size=(160, 120))
    env.reset(seed=3)
    frame = env.render()
    assert frame.shape == (120, 160, 3) and frame.dtype == np.uint8
    assert len(np.unique(frame.reshape(-1, 3), axis=0)) > 50  # heat map, borders, agents
    env.step(np.ones((5, 2)))
    assert not np.array_equal(env.render(), frame)
    assert CoverageEnv(5, grid=16).render() is None
    v = CoverageVecEnv(2, 3, grid=32, seed=0, render_mode="rgb_array", render_size=(64, 64))
    frames = v.render()
    assert len(frames) == 2 and frames[0].shape == (64, 64, 3)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"num_agents": 0}, "no agents"),
        ({"dynamics": "car"}, "dynamics must be"),
        ({"dt": 0.0}, "dt must be finite and > 0"),
        ({"density": "bogus"}, "unknown density term"),
        ({"components": (3, 1)}, "components must be 1 <= min <= max"),
        ({"grid": 0}, "invalid grid"),
        ({"world": (0, 0, -1, 1)}, "invalid world rectangle"),
        ({"render_mode": "human"}, "render_mode"),
        ({"patch": (0, 1.0)}, "patch"),
    ],
)
def test_bad_env_options_are_value_errors(kwargs, message):
    args = {"num_agents": 4, "grid": 16, **kwargs}
    with pytest.raises(ValueError) as e:
        CoverageEnv(**args)
    assert message in str(e.value)


def test_bad_actions_are_value_errors():
    env = CoverageVecEnv(2, 3, grid=16, seed=0)
    env.reset()
    with pytest.raises(ValueError, match=r"actions must have shape \(2, 3, 2\)"):
        env.step(np.zeros((2, 4, 2)))
