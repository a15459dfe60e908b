"""``ExternalVecEnv``: a third-party PettingZoo ParallelEnv behind the VecEnv interface, checked by hand.

``Tiny`` below is a hand-written ParallelEnv whose three agents differ in every size: ``a`` observes 3
values and has Discrete(2) actions, ``b`` observes 5 values and has Discrete(4, start=1) actions, ``c``
observes 2 values and has Box(-1, 1, (3,)) actions. Agent ``a`` terminates after ``terminate_at`` steps;
every agent is truncated at ``max_cycles``. Its rewards are what each agent did, so the mapping from
soft vectors to env actions can be read off the rewards.
"""

from __future__ import annotations

import pickle

import numpy as np
import pytest
from gymnasium import spaces
from pettingzoo import ParallelEnv

from macph.configs import ConfigError
from macph.envs import external as ext
from macph.envs.external import ExternalVecEnv, default_episode_length, env_reference, load_env_factory, seed_for

REF = "tests.envs.test_external:Tiny"


class Tiny(ParallelEnv):
    """Three agents of different sizes; ``a`` terminates early; actions are echoed in the rewards."""

    metadata = {"name": "tiny_v0", "render_modes": ["rgb_array"]}

    def __init__(
        self,
        terminate_at: int = 2,
        max_cycles: int | None = 6,
        action_c: spaces.Space | None = None,
        obs_b: spaces.Space | None = None,
        render_mode: str | None = None,
    ) -> None:
        self.possible_agents = ["a", "b", "c"]
        self.agents: list[str] = []
        self.terminate_at = terminate_at
        if max_cycles is not None:
            self.max_cycles = max_cycles
        self._limit = max_cycles or 10**9
        self.render_mode = render_mode
        self._obs = {
            "a": spaces.Box(-np.inf, np.inf, (3,), np.float32),
            "b": obs_b or spaces.Box(-np.inf, np.inf, (5,), np.float32),
            "c": spaces.Box(-np.inf, np.inf, (2,), np.float32),
        }
        self._act = {
            "a": spaces.Discrete(2),
            "b": spaces.Discrete(4, start=1),
            "c": action_c or spaces.Box(-1.0, 1.0, (3,), np.float32),
        }
        self.received: list[dict] = []
        """The actions dict of every step (what the env was given)."""

    def observation_space(self, agent: str) -> spaces.Space:
        return self._obs[agent]

    def action_space(self, agent: str) -> spaces.Space:
        return self._act[agent]

    def _observe(self, agent: str):
        if agent == "a":
            return np.array([self.t, self.r0, 1.0], np.float32)
        if agent == "b":
            if isinstance(self._obs["b"], spaces.Discrete):
                return self.t % self._obs["b"].n
            return np.array([self.t, self.r0, 2.0, 2.0, 2.0], np.float32)
        return np.array([self.t, self.r0], np.float32)

    def reset(self, seed=None, options=None):
        self.t = 0
        self.r0 = np.float32(np.random.default_rng(seed).random())
        self.agents = list(self.possible_agents)
        return {a: self._observe(a) for a in self.agents}, {a: {} for a in self.agents}

    def step(self, actions):
        assert set(actions) == set(self.agents), f"actions for {sorted(actions)}, live agents {self.agents}"
        self.received.append(dict(actions))
        self.t += 1
        rew = {
            "a": float(actions["a"]) if "a" in actions else 0.0,
            "b": 10.0 * actions["b"] if "b" in actions else 0.0,
            "c": float(np.sum(actions["c"])) if "c" in actions else 0.0,
        }
        acting = list(self.agents)
        terms = {a: a == "a" and self.t >= self.terminate_at for a in acting}
        truncs = {a: self.t >= self._limit for a in acting}
        obs = {a: self._observe(a) for a in acting}
        self.agents = [a for a in acting if not (terms[a] or truncs[a])]
        return obs, {a: rew[a] for a in acting}, terms, truncs, {a: {} for a in acting}

    def render(self):
        return np.full((4, 6, 3), 7 * self.t, np.uint8)


def tiny_factory(**kwargs) -> Tiny:
    return Tiny(**kwargs)


def multidiscrete_factory() -> Tiny:
    """A Tiny whose agent c has MultiDiscrete actions (refused)."""
    return Tiny(action_c=spaces.MultiDiscrete([2, 3]))


def no_render_factory(max_cycles: int = 6) -> Tiny:
    """A Tiny whose constructor takes no render_mode."""
    return Tiny(max_cycles=max_cycles)


def not_an_env() -> dict:
    return {}


NOT_CALLABLE = 3


def soft(a, b, c) -> np.ndarray:
    """One world's soft action vectors ``[3, 4]`` from the agents' own slots (padding zero)."""
    out = np.zeros((3, 4), np.float32)
    out[0, : len(a)], out[1, : len(b)], out[2, : len(c)] = a, b, c
    return out


def make(num_worlds: int = 2, **kw) -> ExternalVecEnv:
    env_kwargs = kw.pop("env_kwargs", {})
    return ExternalVecEnv(REF, num_worlds, seed=5, env_kwargs=env_kwargs, **kw)


def test_spec_pads_observations_and_actions_to_the_largest_agent() -> None:
    env = make()
    s = env.spec
    assert (s.n_agents, s.obs_dim, s.act_heads, s.act_dim, s.episode_length) == (3, 5, (4,), 4, 6)
    assert s.act_mask == ((True, True, False, False), (True, True, True, True), (True, True, True, False))
    assert env.agents == ["a", "b", "c"]
    obs = env.reset(0)
    assert obs.shape == (2, 3, 5) and obs.dtype == np.float32
    r0 = env.envs[0].r0
    np.testing.assert_array_equal(obs[0, 0], [0, r0, 1, 0, 0])  # a: 3 values, then zeros
    np.testing.assert_array_equal(obs[0, 1], [0, r0, 2, 2, 2])  # b: the largest, no padding
    np.testing.assert_array_equal(obs[0, 2], [0, r0, 0, 0, 0])  # c: 2 values, then zeros
    assert env.last_dones.shape == (2, 3) and not env.last_dones.any()


def test_equal_sizes_need_no_mask() -> None:
    env = ExternalVecEnv(REF, 1, 0, env_kwargs={"action_c": spaces.Discrete(2)})  # the factory is Python: any kwargs
    assert env.spec.act_mask is not None  # b still has 4 actions
    env = ExternalVecEnv("mpe2.simple_spread_v4:parallel_env", 1, 0)
    assert env.spec.act_mask is None and env.spec.act_heads == (5,) and env.spec.obs_dim == 18


def test_discrete_actions_are_the_argmax_of_the_own_slots_and_box_actions_pass_in_env_units() -> None:
    env = make(num_worlds=1)
    env.reset(0)
    act = soft([0.3, 0.6], [0.1, 0.2, 0.6, 0.1], [0.2, 0.3, 0.5])[None]
    act[0, 2, :3] = [-0.6, 1.7, 0.0]  # c's Box(-1, 1, (3,)): the learner's actions are in the env's units
    act[0, 0, 2:] = [0.9, 0.9]  # garbage in a's padded slots is never read
    _, rew, done = env.step(act)
    got = env.envs[0].received[-1]
    assert got["a"] == 1  # argmax of [0.3, 0.6]; never 2 or 3, a has two actions
    assert got["b"] == 1 + 2  # Discrete(4, start=1): start + argmax
    np.testing.assert_allclose(got["c"], [-0.6, 1.0, 0.0], atol=1e-6)  # as given, clipped to the box
    assert got["c"].dtype == np.float32
    np.testing.assert_allclose(rew[0], [1.0, 30.0, 0.4], atol=1e-6)
    assert rew.dtype == np.float32 and not done


def test_an_agent_that_terminates_is_absorbing_until_the_next_reset() -> None:
    env = make(num_worlds=2, env_kwargs={"terminate_at": 2})
    env.reset(0)
    act = np.stack([soft([0, 1], [1, 0, 0, 0], [1, 0, 0])] * 2)
    history = []
    for t in range(6):
        obs, rew, done = env.step(act)
        history.append((obs.copy(), rew.copy(), env.last_dones.copy()))
        assert done == (t == 5)
    # step 1: everyone alive; step 2: a terminates (done 1, its reward still counts)
    assert history[0][2].tolist() == [[0, 0, 0]] * 2
    assert history[1][2].tolist() == [[1, 0, 0]] * 2 and history[1][1][0, 0] == 1.0
    # steps 3..6: a's observation held, reward 0, done 1; the env is never given an action for it
    for obs, rew, dones in history[2:]:
        np.testing.assert_array_equal(obs[:, 0], history[1][0][:, 0])
        assert (rew[:, 0] == 0).all() and (dones[:, 0] == 1).all()
    assert all("a" not in got for got in env.envs[0].received[2:])
    # b and c are truncated at the env's max_cycles = episode_length: a time limit, done stays 0
    assert (history[-1][2][:, 1:] == 0).all()
    np.testing.assert_array_equal(history[-1][0][0, 1, 0], 6.0)  # b saw the last step
    # the next episode starts everyone again
    env.reset(1)
    assert not env.last_dones.any()
    env.step(act)
    assert "a" in env.envs[0].received[-1]


def test_a_world_whose_agents_are_all_gone_stays_absorbing() -> None:
    env = make(num_worlds=1, episode_length=9, env_kwargs={"max_cycles": 3, "terminate_at": 1})
    logged: list[str] = []
    env.log = logged.append
    ext._WARNED.discard((REF, 9))
    env.reset(0)
    act = soft([1, 0], [0, 1, 0, 0], [0, 0, 1])[None]
    steps = [env.step(act) for _ in range(9)]
    assert len(env.envs[0].received) == 3  # the env is not stepped once every agent is gone
    last_obs = steps[2][0]
    for obs, rew, _ in steps[3:]:
        np.testing.assert_array_equal(obs, last_obs)
        assert not rew.any()
    # the truncating step bootstraps (done 0 for b and c), the absorbing steps after it are done 1
    env.reset(0)
    dones = []
    for _ in range(9):
        env.step(act)
        dones.append(env.last_dones[0].tolist())
    assert dones[0] == [1, 0, 0] and dones[2] == [1, 0, 0] and dones[3] == [1, 1, 1]
    assert len(logged) == 1 and "episode_length" in logged[0] and "limit is 3" in logged[0]


def test_team_reward_is_the_mean_over_agents() -> None:
    own = make(num_worlds=1)
    team = make(num_worlds=1, reward="team")
    act = soft([0, 1], [0, 0, 1, 0], [-1, -1, 1])[None]
    own.reset(0)
    team.reset(0)
    r_own = own.step(act)[1]
    r_team = team.step(act)[1]
    np.testing.assert_allclose(r_own[0], [1.0, 30.0, -1.0], atol=1e-6)  # c: sum([-1, -1, 1])
    np.testing.assert_allclose(r_team[0], [10.0] * 3, rtol=1e-6)


def test_every_copy_and_episode_gets_its_own_reproducible_seed() -> None:
    env = make(num_worlds=3)
    a = env.reset(4)
    assert [e.r0 for e in env.envs] == [np.float32(np.random.default_rng(seed_for(5, w, 4)).random()) for w in range(3)]
    b = env.reset(5)
    again = make(num_worlds=3).reset(4)
    np.testing.assert_array_equal(a, again)
    assert len({float(x) for x in a[:, 0, 1]} | {float(x) for x in b[:, 0, 1]}) == 6
    assert seed_for(5, 0, 4) == int(np.random.SeedSequence(5, spawn_key=(0, 4)).generate_state(1, np.uint32)[0])
    assert env.reset_evaluation(2)[0, 0, 1] == make(num_worlds=3).reset(2)[0, 0, 1]


def test_non_box_observations_are_flattened() -> None:
    env = make(num_worlds=1, env_kwargs={"obs_b": spaces.Discrete(3)})
    assert env.spec.obs_dim == 3  # a: 3, b: one-hot of 3, c: 2
    obs = env.reset(0)
    np.testing.assert_array_equal(obs[0, 1], [1, 0, 0])  # t = 0 -> one-hot 0
    obs, _, _ = env.step(np.zeros((1, 3, 4), np.float32))
    np.testing.assert_array_equal(obs[0, 1], [0, 1, 0])


@pytest.mark.parametrize(
    "kwargs, needle",
    [
        ({"action_c": spaces.MultiDiscrete([2, 3])}, "agent 'c': action space MultiDiscrete"),
        ({"action_c": spaces.Box(-np.inf, np.inf, (2,))}, "unbounded"),
        ({"action_c": spaces.Box(0, 1, (2, 2))}, "not a vector Box"),
        ({"action_c": spaces.Dict({"x": spaces.Discrete(2)})}, "not supported"),
        ({"obs_b": spaces.Sequence(spaces.Discrete(2))}, "agent 'b': observation space Sequence"),
    ],
)
def test_unsupported_spaces_are_refused_naming_the_agent(kwargs, needle) -> None:
    with pytest.raises(ConfigError, match=needle.replace("(", r"\(")):
        make(num_worlds=1, env_kwargs=kwargs)


def test_episode_length_defaults_to_the_env_limit_or_must_be_given() -> None:
    assert make(num_worlds=1, env_kwargs={"max_cycles": 4}).episode_length == 4
    assert default_episode_length(REF, {"max_cycles": 7}) == 7
    assert default_episode_length("mpe2.simple_tag_v4:parallel_env", {"max_cycles": 30}) == 30
    with pytest.raises(ConfigError, match="episode_length"):
        default_episode_length(REF, {"max_cycles": None})
    with pytest.raises(ConfigError, match="episode_length"):
        make(num_worlds=1, env_kwargs={"max_cycles": None})
    assert make(num_worlds=1, episode_length=3, env_kwargs={"max_cycles": None}).episode_length == 3


@pytest.mark.parametrize(
    "ref, needle",
    [
        ("no_such_module_xyz:make", "cannot import module 'no_such_module_xyz'"),
        ("tests.envs.test_external:nope", "has no attribute 'nope'"),
        ("tests.envs.test_external:NOT_CALLABLE", "not a callable"),
        ("tests.envs.test_external:not_an_env", "returned a dict, not a PettingZoo ParallelEnv"),
        ("mpe2.simple_spread_v4:env", "an AEC env"),
        ("mpe2.simple_spread_v4", "module:callable"),
        (":x", "module:callable"),
    ],
)
def test_bad_env_references_are_clear_errors(ref, needle) -> None:
    with pytest.raises(ConfigError, match=needle):
        ExternalVecEnv(ref, 1, 0)


def test_constructor_errors_name_the_call() -> None:
    with pytest.raises(ConfigError, match=r"Tiny\(bogus=1\) raised TypeError"):
        ExternalVecEnv(REF, 1, 0, env_kwargs={"bogus": 1})


def test_callables_are_recorded_by_importable_name_only() -> None:
    assert env_reference(tiny_factory) == "tests.envs.test_external:tiny_factory"
    assert env_reference(Tiny) == REF
    assert load_env_factory(REF) is Tiny
    with pytest.raises(ConfigError, match="no importable name"):
        env_reference(lambda: Tiny())

    def local() -> Tiny:
        return Tiny()

    with pytest.raises(ConfigError, match="no importable name"):
        env_reference(local)
    main_like = type("F", (), {"__call__": lambda self: Tiny()})
    f = main_like()
    f.__module__, f.__qualname__ = "__main__", "make"  # type: ignore[attr-defined]
    with pytest.raises(ConfigError, match="__main__"):
        env_reference(f)


def test_the_env_is_never_pickled() -> None:
    with pytest.raises(TypeError, match="not pickled"):
        pickle.dumps(make(num_worlds=1))


def test_step_checks_shape_and_episode_end() -> None:
    env = make(num_worlds=2, episode_length=2)
    env.reset(0)
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros((2, 3, 5), np.float32))
    env.step(np.zeros((2, 3, 4), np.float32))
    env.step(np.zeros((2, 3, 4), np.float32))
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros((2, 3, 4), np.float32))


def test_render_uses_the_one_copy_built_with_render_mode() -> None:
    env = make(num_worlds=3, render_mode="rgb_array", render_world=1)
    assert [e.render_mode for e in env.envs] == [None, "rgb_array", None]
    env.reset(0)
    env.step(np.zeros((3, 3, 4), np.float32))
    frame = env.render()
    assert frame.shape == (4, 6, 3) and frame.dtype == np.uint8 and (frame == 7).all()
    with pytest.raises(ConfigError, match="without render_mode"):
        make(num_worlds=1).render()


@pytest.mark.parametrize(
    "module, kwargs, sizes",
    [
        ("simple_spread_v4", {}, ([18] * 3, [5] * 3)),
        ("simple_tag_v4", {"num_good": 1}, ([16, 16, 16, 14], [5] * 4)),
        ("simple_speaker_listener_v4", {}, ([3, 11], [3, 5])),
        ("simple_speaker_listener_v4", {"continuous_actions": True}, ([3, 11], [3, 5])),
    ],
)
def test_mpe2_envs_map_onto_the_interface(module, kwargs, sizes) -> None:
    pytest.importorskip("mpe2")
    env = ExternalVecEnv(f"mpe2.{module}:parallel_env", 2, 0, env_kwargs=kwargs)
    obs_sizes, act_sizes = sizes
    assert [s.obs_size for s in env.spaces] == obs_sizes and [s.act_size for s in env.spaces] == act_sizes
    assert env.spec.obs_dim == max(obs_sizes) and env.spec.act_heads == (max(act_sizes),)
    assert env.episode_length == 25
    obs = env.reset(3)
    for i, n in enumerate(obs_sizes):
        assert not obs[:, i, n:].any()
    rng = np.random.default_rng(0)
    total = np.zeros((2, len(obs_sizes)))
    for _ in range(25):
        p = rng.dirichlet(np.ones(env.act_dim), size=(2, env.n_agents)).astype(np.float32)
        p *= np.array([[k < n for k in range(env.act_dim)] for n in act_sizes], np.float32)
        obs, rew, done = env.step(p / p.sum(-1, keepdims=True))
        total += rew
    assert done and np.isfinite(total).all() and not env.last_dones.any()


def test_the_random_baseline_is_uniform_over_each_space() -> None:
    """Tiny over 6 steps: a (Discrete(2), reward = its action, terminates after step 2) earns 2 * 0.5 = 1;
    b (Discrete(4, start=1), reward 10 * action) 6 * 25 = 150; c (Box(-1, 1, (3,)), reward = their sum) 0; the
    mean over agents 151 / 3 = 50.33. 4,000 episodes: b's episode sd is 10 * sqrt(1.25 * 6) / 3 = 9.1, so the
    mean's sd is 0.14 and 1.0 is 7 of them."""
    got = ext.random_returns(REF, episodes=4000, seed=0)
    assert got.shape == (4000,)
    assert got.mean() == pytest.approx(151 / 3, abs=1.0)
    assert got.std() == pytest.approx(np.sqrt(100 * 1.25 * 6 + 2 * 0.25 + 6 * 3 / 3) / 3, rel=0.1)
