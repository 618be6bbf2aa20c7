"""Context by model evidence from Python: ``context="evidence"`` on a bank
whose calibrations carry their fit statistics (written here beside the bank,
as the reproduction writes them), the filter's posterior, evidence and
``unknown`` flag in the step dict, and clear errors without calibrations or
with bad settings."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import pytest

import aifnav


def test_the_step_dict_carries_the_filter(calibrated_bank: Path) -> None:
    agent = aifnav.Agent.load(calibrated_bank, mode="global", hypotheses=4, context="evidence")
    env = gym.make("aifnav/Squares-v0")
    obs, info = env.reset(seed=0)
    agent.reset(info["pose"][:2])
    record = agent.step(obs)
    evidence = record["context"]["evidence"]
    assert len(evidence["posterior"]) == 3  # two contexts and unknown
    assert abs(sum(evidence["posterior"]) - 1.0) < 1e-9
    assert len(evidence["log_evidence"]) == 2 and len(evidence["mse"]) == 2
    assert isinstance(evidence["unknown"], bool)
    assert record["context"]["active"] == evidence["best_known"]
    # The thesis mode keeps the vote: no filter in its dict.
    thesis = aifnav.Agent.load(calibrated_bank)
    thesis.reset([0.0, 0.0])
    assert "evidence" not in thesis.step(obs)["context"]
    env.close()


def test_the_filter_with_its_settings_is_deterministic(calibrated_bank: Path) -> None:
    path = calibrated_bank
    env = gym.make("aifnav/Circles-v0")
    obs, info = env.reset(seed=3)
    runs = []
    for _ in range(2):
        agent = aifnav.Agent.load(
            path, mode="global", hypotheses=4, context={"rule": "evidence", "hazard": 0.05, "unknown": False}
        )
        agent.reset(info["pose"][:2])
        runs.append([agent.step(obs)["context"]["evidence"]["posterior"] for _ in range(3)])
    assert runs[0] == runs[1]
    assert len(runs[0][0]) == 2  # no unknown state
    env.close()


@pytest.mark.parametrize(
    ("context", "match"),
    [
        ("evidence", "fit_mse"),
        ({"rule": "evidence", "hazard": 1.5}, "hazard"),
        ({"rule": "telepathy"}, "telepathy"),
    ],
)
def test_bad_context_settings(bank: Path, context: object, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        aifnav.Agent.load(bank, mode="global", context=context)
