"""Teams of agents (names before the last ``_``) and their returns."""

from __future__ import annotations

import numpy as np
import pytest

from macph.metrics import default_agent_names, team_of, team_returns, team_scores, teams


def test_team_is_the_name_before_the_last_underscore() -> None:
    assert team_of("adversary_0") == "adversary"
    assert team_of("agent_12") == "agent"
    assert team_of("red_tank_3") == "red_tank"
    assert team_of("speaker") == "speaker"  # no "_": a team of its own name
    assert team_of("_0") == "_0"  # nothing before the "_": the whole name
    tag = ["adversary_0", "adversary_1", "adversary_2", "agent_0"]
    assert teams(tag) == {"adversary": [0, 1, 2], "agent": [3]}
    assert teams(["speaker_0", "listener_0"]) == {"speaker": [0], "listener": [1]}
    assert teams(default_agent_names(3)) == {"agent": [0, 1, 2]}  # the built-in scenarios: one team
    assert teams(["b_0", "a_0", "b_1"]) == {"b": [0, 2], "a": [1]}  # in order of each team's first agent


def test_team_returns_and_final_window_scores() -> None:
    agents = ["adversary_0", "adversary_1", "agent_0"]
    rng = np.random.default_rng(0)
    per_agent = rng.normal(size=(2, 12, 3)).astype(np.float32)  # [R, episodes, N]
    got = team_returns(per_agent, agents)
    np.testing.assert_allclose(got["adversary"], per_agent[:, :, :2].mean(axis=2), rtol=1e-6)
    np.testing.assert_allclose(got["agent"], per_agent[:, :, 2], rtol=1e-6)
    # last 2 points of 3 episodes: episodes 6..11; from episode 3 on, the same window
    scores = team_scores(per_agent, agents, every=3, window=2)
    np.testing.assert_allclose(scores["agent"], per_agent[:, 6:, 2].mean(axis=1), rtol=1e-6)
    np.testing.assert_allclose(team_scores(per_agent, agents, 3, 2, start=3)["agent"], scores["agent"], rtol=1e-6)
    with pytest.raises(ValueError, match="needs M=4"):
        team_scores(per_agent, agents, 3, 4, start=3)
    with pytest.raises(ValueError, match="3 agents"):
        team_returns(per_agent[:, :, :2], agents)
