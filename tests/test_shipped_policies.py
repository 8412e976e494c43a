"""The Gym behaviour policies shipped in the package do, in D4RL v2's env, what their
manifests say: a fresh 10-episode D4RL score (sampled actions, as the data is collected, other
starts) within 3 standard errors of the manifest's 20-episode figure (the error of the
difference of the two means, from the manifest's own episode spread), and a medium policy is a
medium one: well above random (0) and well below D4RL's expert (100), and an expert one scores
above its env's medium policy."""

from __future__ import annotations

import json

import numpy as np
import pytest

from superb.data.generators.gym_policy import ASSETS

EPISODES = 10
SHIPPED = sorted(ASSETS.glob("*-medium.msgpack")) + sorted(ASSETS.glob("*-expert.msgpack"))


def test_some_behaviour_policies_ship() -> None:
    assert any(p.name.endswith("-medium.msgpack") for p in SHIPPED)


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.stem)
def test_shipped_policy_scores_what_its_manifest_says(path) -> None:
    from superb.data.generators.controller import Controller
    from superb.data.generators.gym_v2 import make_gym_v2_env
    from superb.envs.scoring import d4rl_score

    manifest = json.loads(path.with_suffix(".json").read_text())
    env, level = manifest["env"], manifest["level"]
    assert path.stem == f"{env}-{level}"
    for field in ("training", "step", "wall_seconds_at_step", "measured", "sac"):
        assert manifest[field] is not None, field
    policy = Controller(path)
    rng = np.random.default_rng(123)
    returns = []
    gym_env = make_gym_v2_env(env)
    for episode in range(EPISODES):
        obs, _ = gym_env.reset(seed=500 + episode)
        total, done = 0.0, False
        while not done:
            obs, reward, terminated, truncated, _ = gym_env.step(policy.sample(obs, rng))
            total, done = total + reward, terminated or truncated
        returns.append(total)
    gym_env.close()
    score = d4rl_score(env, float(np.mean(returns)))
    measured = manifest["measured"]
    spread = d4rl_score(env, measured["return_sampled_std"]) - d4rl_score(env, 0.0)
    error = np.sqrt(spread**2 / EPISODES + spread**2 / measured["episodes"])
    assert abs(score - measured["score_sampled"]) < max(3 * error, 5.0), (score, measured)
    if level == "medium":
        assert 20.0 < score < 85.0
        assert manifest["measured"]["score_sampled"] >= manifest["selection"]["medium_score"] - 15
    medium = ASSETS / f"{env}-medium.json"
    if level == "expert" and medium.exists():
        assert score > json.loads(medium.read_text())["measured"]["score_sampled"] + 10
