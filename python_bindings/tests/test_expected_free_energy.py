"""The expected-free-energy policy through the Python agent: selected by the
``policy`` keyword, its step dict carries the hypotheses' weights, their
entropy and every candidate's G split into risk and ambiguity; its moves go
to an env in ``action_mode="delta"``. On an untrained bank: the plumbing,
not the accuracy."""

from __future__ import annotations

import math
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import aifnav


def test_the_step_dict_holds_weights_entropy_and_each_candidates_g(bank: Path) -> None:
    agent = aifnav.Agent.load(bank, mode="global", hypotheses=6, action_mode="delta", policy="expected_free_energy")
    env = gym.make("aifnav/Squares-v0")
    obs, _ = env.reset(seed=3)
    agent.reset([0.0, 0.0])
    rec = agent.step(obs["image"] if isinstance(obs, dict) else obs)
    weights = [h["weight"] for h in rec["hypotheses"]]
    assert len(weights) == 6 and all(0.0 <= w <= 1.0 for w in weights)
    assert math.isclose(sum(weights), 1.0, rel_tol=1e-9)
    entropy = -sum(w * math.log(w) for w in weights if w > 0.0)
    assert math.isclose(rec["hypothesis_entropy"], entropy, rel_tol=1e-9, abs_tol=1e-12)
    efe = rec["efe"]
    assert efe["horizon"] == 1 and efe["modes"] >= 1
    # Standing still and the 8 compass moves of 0.5 m and of 0.125 m.
    assert len(efe["candidates"]) == 17 and efe["candidates"][0]["move_m"] == [0.0, 0.0]
    for c in efe["candidates"]:
        assert c["g"] == pytest.approx(c["risk"] + c["ambiguity"])
        assert c["risk"] == 0.0  # no goal: pure localization
        assert -math.log(6) - 1e-9 <= c["ambiguity"] <= 1e-9
        assert c["plan_g"] is None
    chosen = efe["candidates"][efe["chosen"]]
    g = [c["g"] for c in efe["candidates"]]
    if efe["reach"] is None:
        assert chosen["g"] == min(g)
    else:
        # Every candidate tied within the horizon (relative 1e-6) while the
        # modes disagreed: the choice looked further along straight lines.
        assert efe["reach"] >= 2 and max(g) - min(g) <= 1e-6 * (1.0 + abs(min(g)))
    # The chosen move is the step's relative action, metres.
    assert rec["action"]["delta"]["offset_m"] == pytest.approx(chosen["move_m"])


def test_a_deeper_search_and_scripted_moves_are_selectable(bank: Path) -> None:
    frame = np.zeros((80, 80, 3), np.uint8)
    deep = aifnav.Agent.load(
        bank, mode="global", hypotheses=4, action_mode="delta", policy={"rule": "expected_free_energy", "horizon": 2, "beam": 2}
    )
    deep.reset([0.0, 0.0])
    rec = deep.step(frame)
    assert rec["efe"]["horizon"] == 2
    assert sum(c["plan_g"] is not None for c in rec["efe"]["candidates"]) <= 2
    moves = aifnav.Agent.load(
        bank, mode="global", hypotheses=4, action_mode="delta", policy={"rule": "scripted_moves", "moves": [[0.5, 0.0], [0.0, -0.5]]}
    )
    moves.reset([0.0, 0.0])
    offsets = [moves.step(frame)["action"]["delta"]["offset_m"] for _ in range(3)]
    assert offsets == [[0.5, 0.0], [0.0, -0.5], [0.5, 0.0]]
    # The thesis mode has no weights and no EFE part.
    thesis = aifnav.Agent.load(bank)
    thesis.reset([0.0, 0.0])
    rec = thesis.step(frame)
    assert "hypothesis_entropy" not in rec and "efe" not in rec
    assert all("weight" not in h for h in rec["hypotheses"])


@pytest.mark.parametrize(
    ("policy", "message"),
    [
        ({"rule": "expected_free_energy", "candidates": []}, "the candidate set is empty"),
        ({"rule": "expected_free_energy", "horizon": 0}, "outside the supported depths 1..=3"),
        ({"rule": "expected_free_energy", "horizon": 4}, "outside the supported depths 1..=3"),
        ({"rule": "expected_free_energy", "candidates": [[1.0]]}, "has 1 values"),
    ],
)
def test_bad_policies_are_value_errors(bank: Path, policy: dict[str, object], message: str) -> None:
    with pytest.raises(ValueError, match=message):
        aifnav.Agent.load(bank, mode="global", action_mode="delta", policy=policy)
    # Absolute actions are not moves.
    with pytest.raises(ValueError, match="action_mode = delta"):
        aifnav.Agent.load(bank, mode="global", policy="expected_free_energy")


def test_the_weights_filter_and_lm_steps_per_frame_are_keywords(bank: Path) -> None:
    frame = np.zeros((80, 80, 3), np.uint8)
    runs = {}
    for name, extra in {"frame": {}, "filter": {"hypothesis_filter": {"memory": 0.5}}}.items():
        agent = aifnav.Agent.load(bank, mode="global", hypotheses=6, action_mode="delta", lm_steps_per_frame=2, **extra)
        agent.reset([0.0, 0.0])
        recs = [agent.step(frame) for _ in range(3)]
        runs[name] = [[h["weight"] for h in r["hypotheses"]] for r in recs]
        for w in runs[name]:
            assert math.isclose(sum(w), 1.0, rel_tol=1e-9)
    # The first frame has no prior to carry; later frames differ by the filter.
    assert runs["frame"][0] == pytest.approx(runs["filter"][0], abs=1e-12)
    assert runs["frame"][2] != pytest.approx(runs["filter"][2], abs=1e-12)
