"""The agent's evaluations (thesis mode, optionally the global mode), run in
the main process or in a second process alongside PPO's training."""

from __future__ import annotations

import multiprocessing
import os
from concurrent.futures import Future, ProcessPoolExecutor
from pathlib import Path

from .evaluation import Evaluation, evaluate
from .pairs import ENV_KWARGS, Pair
from .policies import AgentPolicy

__all__ = ["evaluate_agents", "start_agent_worker"]


def evaluate_agents(models: Path, pairs: list[Pair], hypotheses: int | None) -> list[Evaluation]:
    """The thesis-mode agent and, with ``hypotheses``, the global mode with
    that many hypotheses, on every pair."""
    print("evaluating: agent (thesis)", flush=True)
    out = [evaluate("agent (thesis)", AgentPolicy(models), pairs, ENV_KWARGS)]
    if hypotheses is not None:
        print(f"evaluating: agent (global, K = {hypotheses})", flush=True)
        policy = AgentPolicy(models, mode="global", **{"global": {"hypotheses": hypotheses}})
        out.append(evaluate(f"agent (global, K = {hypotheses})", policy, pairs, ENV_KWARGS))
    return out


def _one_thread() -> None:
    # Before the worker's first rayon call: the agent's kernels on one core,
    # the other is PPO's (torch on one thread).
    os.environ["RAYON_NUM_THREADS"] = "1"


def start_agent_worker(models: Path, pairs: list[Pair], hypotheses: int | None) -> tuple[ProcessPoolExecutor, Future[list[Evaluation]]]:
    """Starts :func:`evaluate_agents` in a second (spawned) process whose
    agent runs on one thread; returns the pool and the pending result."""
    pool = ProcessPoolExecutor(max_workers=1, mp_context=multiprocessing.get_context("spawn"), initializer=_one_thread)
    return pool, pool.submit(evaluate_agents, models, pairs, hypotheses)
