"""Rerun recordings of aifnav runs, to scrub through in the Rerun viewer.

Three entry points, one entity layout:

- :func:`log_rollout` records an agent's run: the step dicts of
  :func:`aifnav.rollout` (the one env + agent loop; or of a Python loop of
  ``Agent.step`` with each dict's ``pose`` set to the true pose)::

      steps = aifnav.rollout(agent, env, 100)
      aifnav.recording.log_rollout(steps, env, "run.rrd", agent=agent)  # rerun run.rrd

- ``python -m aifnav.recording RUN.json OUT.rrd`` records a run the
  ``aifnav`` CLI wrote (``aifnav localize|navigate|context --rerun OUT.rrd``
  calls it): the same step dicts, with the world and the model bank.

- :class:`RecordRerun`, a Gymnasium wrapper (like ``RecordVideo``) that
  records any policy's episodes: frames, the goal, poses, rewards.

Frames are re-rendered from the recorded poses (the env is deterministic:
the same pose gives the same frame), and the decoder's predictions are
recomputed from the recorded beliefs with ``agent`` (the same decoders give
the same image), so a run's records stay small and a recording can be made
after the run.

Entities, on the ``step`` timeline (and ``episode`` for the wrapper):

- images: ``camera``; ``prediction`` (the active decoder's image at the
  reported hypothesis' prior belief, the one its image MSE was measured
  against) and ``error`` (``|camera - prediction|``), given ``agent``;
  ``belief_view`` (the world rendered at the reported belief); ``goal``;
- the 2-D map, metres: ``map/robot`` (arrow of the true pose),
  ``map/trajectory``, ``map/belief``, ``map/hypotheses`` (every finite
  hypothesis, its radius growing with its weight when the record has
  weights), ``map/ellipse_95`` (a line strip: Rerun's ellipse type has no
  rotation), ``map/goal``, ``map/area``;
- time series: ``metrics/free_energy``, ``metrics/image_mse``,
  ``metrics/pose_error_m``, ``metrics/reward``, ``metrics/distance_m``,
  ``metrics/heading_error_rad``, ``metrics/hypothesis_entropy`` (when the
  record has it), ``context/posterior/<world>`` (the evidence filter's
  posterior, and ``context/posterior/unknown``) or
  ``context/probability/<world>`` (the classifier's), ``context/unknown``;
- text: ``context/active`` (the active context's world, or ``unknown``).

Needs ``rerun-sdk`` (``pip install aifnav[rerun]``); its recording API is
pinned to the 0.47 series, which writes files the 0.47 viewer opens.
"""

from __future__ import annotations

import math
import os
import sys
from collections.abc import Mapping, Sequence
from typing import Any

import gymnasium as gym
import numpy as np

__all__ = ["SUPPORTED", "RecordRerun", "blueprint", "check_version", "log_rollout", "open_recording", "record_cli_run", "RUN_FORMAT"]

#: Length of the heading arrow on the map, metres.
ARROW_M = 0.4


def _rerun() -> Any:
    try:
        import rerun as rr
    except ImportError as e:
        raise gym.error.DependencyNotInstalled(
            "Rerun recordings need the rerun-sdk package: pip install 'aifnav[rerun]' "
            "(or pip install 'rerun-sdk>=0.47,<0.48')"
        ) from e
    check_version(rr.__version__)
    return rr


#: The rerun-sdk series the recording code is written for.
SUPPORTED = (0, 47)


def check_version(version: str) -> None:
    """Refuses a rerun-sdk outside :data:`SUPPORTED` (its logging API changes
    between minor versions, so another one would fail mid-run or write what
    the pinned viewer cannot read)."""
    try:
        major, minor = (int(p) for p in version.split(".")[:2])
    except ValueError as e:
        raise gym.error.DependencyNotInstalled(f"cannot read the rerun-sdk version {version!r}") from e
    if (major, minor) != SUPPORTED:
        raise gym.error.DependencyNotInstalled(
            f"rerun-sdk {version} is installed; aifnav.recording supports the "
            f"{SUPPORTED[0]}.{SUPPORTED[1]} series: pip install 'rerun-sdk>={SUPPORTED[0]}.{SUPPORTED[1]},"
            f"<{SUPPORTED[0]}.{SUPPORTED[1] + 1}'"
        )


def blueprint() -> Any:
    """The viewer layout of a recording: the images side by side, the map,
    the context's text log, and the time series grouped by scale."""
    _rerun()
    import rerun.blueprint as rrb

    images = rrb.Grid(
        *(rrb.Spatial2DView(origin=e, name=e) for e in ("camera", "prediction", "error", "belief_view", "goal"))
    )
    series = rrb.Vertical(
        rrb.TimeSeriesView(origin="metrics/free_energy", name="free energy"),
        rrb.TimeSeriesView(origin="metrics", contents=["metrics/image_mse", "metrics/hypothesis_entropy"], name="image MSE, entropy"),
        rrb.TimeSeriesView(
            origin="metrics",
            contents=["metrics/pose_error_m", "metrics/distance_m", "metrics/heading_error_rad", "metrics/reward"],
            name="errors (m, rad), reward",
        ),
        rrb.TimeSeriesView(origin="context", contents=["context/posterior/**", "context/probability/**", "context/unknown"], name="context"),
    )
    side = rrb.Vertical(rrb.Spatial2DView(origin="map", name="map (m)"), rrb.TextLogView(origin="context/active", name="active context"), row_shares=[3, 1])
    return rrb.Blueprint(rrb.Horizontal(images, side, series, column_shares=[2, 2, 2]), collapse_panels=True)


def open_recording(
    path: str | os.PathLike[str] | None = None,
    *,
    application_id: str = "aifnav",
    recording_id: str | None = None,
    spawn: bool = False,
) -> Any:
    """A new ``rerun.RecordingStream`` writing to the ``.rrd`` file ``path``
    (its folder must exist), or to a spawned viewer with ``spawn=True``.

    ``recording_id`` names the recording (same id: the viewer merges the
    runs); by default Rerun draws a fresh one.
    """
    rr = _rerun()
    if (path is None) == (not spawn):
        raise ValueError("give exactly one of path (an .rrd file) and spawn=True")
    rec = rr.RecordingStream(application_id, recording_id=recording_id)
    if path is not None:
        path = os.fspath(path)
        folder = os.path.dirname(os.path.abspath(path))
        if not os.path.isdir(folder):
            raise FileNotFoundError(f"the folder of the recording {path!r} does not exist")
        if not os.access(folder, os.W_OK):
            raise PermissionError(f"the folder of the recording {path!r} is not writable")
        rec.save(path)
    else:
        rec.spawn()
    rec.send_blueprint(blueprint())
    return rec


def _arrow(rr: Any, pose: Sequence[float], color: tuple[int, int, int]) -> Any:
    x, y, yaw = float(pose[0]), float(pose[1]), float(pose[2]) if len(pose) > 2 else 0.0
    return rr.Arrows2D(
        origins=[[x, y]], vectors=[[ARROW_M * math.cos(yaw), ARROW_M * math.sin(yaw)]], colors=[color]
    )


def _ellipse(e: Mapping[str, Any], n: int = 48) -> list[list[float]]:
    cx, cy = e["center_m"][:2]
    a, b, t = e["semi_major_m"], e["semi_minor_m"], e["angle_rad"]
    pts = []
    for i in range(n + 1):
        s = 2 * math.pi * i / n
        u, v = a * math.cos(s), b * math.sin(s)
        pts.append([cx + u * math.cos(t) - v * math.sin(t), cy + u * math.sin(t) + v * math.cos(t)])
    return pts


def _log_area(rr: Any, rec: Any, area: Sequence[float]) -> None:
    x0, x1, y0, y1 = (float(v) for v in area)
    rec.log(
        "map/area",
        rr.LineStrips2D([[[x0, y0], [x1, y0], [x1, y1], [x0, y1], [x0, y0]]], colors=[[128, 128, 128]]),
        static=True,
    )


def _base(env: gym.Env[Any, Any]) -> Any:
    from aifnav.envs import AifnavEnv

    base = env.unwrapped
    if not isinstance(base, AifnavEnv):
        raise TypeError(f"a recording needs an aifnav env (or a wrapper of one), got {type(base).__name__}")
    return base


def _hypothesis_radii(hyps: Sequence[Mapping[str, Any]]) -> list[float] | float:
    """Point radii, metres: growing with the weight when the record has
    weights (a weight-1 hypothesis is 0.15 m, a negligible one 0.03 m)."""
    weights = [h.get("weight") for h in hyps]
    if any(w is None for w in weights):
        return 0.06
    return [0.03 + 0.12 * math.sqrt(max(float(w), 0.0)) for w in weights]


def _log_context(rr: Any, rec: Any, context: Mapping[str, Any], worlds: Sequence[str]) -> None:
    active = int(context["active"])
    evidence = context.get("evidence")
    unknown = bool(evidence and evidence.get("unknown"))
    name = worlds[active] if active < len(worlds) else str(active)
    rec.log("context/active", rr.TextLog("unknown" if unknown else name))
    rec.log("context/unknown", rr.Scalars(1.0 if unknown else 0.0))
    if evidence:
        labels = [*worlds, "unknown"]
        for label, p in zip(labels, evidence["posterior"], strict=False):
            rec.log(f"context/posterior/{label}", rr.Scalars(float(p)))
    elif context.get("probabilities"):
        for label, p in zip(worlds, context["probabilities"], strict=False):
            rec.log(f"context/probability/{label}", rr.Scalars(float(p)))


def _prediction(agent: Any, s: Mapping[str, Any]) -> np.ndarray | None:
    """The active decoder's image at the reported hypothesis' prior belief."""
    hyps = s.get("hypotheses") or []
    best = s.get("best")
    if agent is None or best is None or best >= len(hyps) or "prior_m" not in hyps[best]:
        return None
    return agent.predict(hyps[best]["prior_m"], context=int(s["context"]["active"]))


def log_rollout(
    steps: Sequence[Mapping[str, Any]],
    env: gym.Env[Any, Any],
    path: str | os.PathLike[str] | None = None,
    *,
    agent: Any = None,
    recording: Any = None,
    application_id: str = "aifnav",
) -> Any:
    """Records the step dicts of :func:`aifnav.rollout` (run in ``env``) to
    ``path`` (an ``.rrd`` file, complete when this returns) or to
    ``recording`` (a ``rerun.RecordingStream``, e.g. from
    :func:`open_recording`, left open for more), and returns the stream.

    Frames (the goal's too) are rendered at the recorded poses, so the env
    may have moved on since the run. With ``agent`` (the run's
    :class:`aifnav.Agent`, or one loaded from the same bank) the decoder's
    prediction and error images and the context names are recorded too."""
    rr = _rerun()
    base = _base(env)
    if (path is None) == (recording is None):
        raise ValueError("give exactly one of path and recording")
    worlds = list(agent.worlds) if agent is not None else []
    rec = recording if recording is not None else open_recording(path, application_id=application_id)
    _log_area(rr, rec, base._core.area)
    trajectory: list[list[float]] = []
    for s in steps:
        if "pose" not in s or "step" not in s:
            raise ValueError("log_rollout takes the step dicts of aifnav.rollout (with 'pose' and 'step')")
        rec.set_time("step", sequence=int(s["step"]))
        pose = [float(v) for v in s["pose"]]
        camera = base.render_at(pose)
        rec.log("camera", rr.Image(camera))
        prediction = _prediction(agent, s)
        if prediction is not None:
            rec.log("prediction", rr.Image(prediction))
            error = np.abs(camera.astype(np.int16) - prediction.astype(np.int16)).astype(np.uint8)
            rec.log("error", rr.Image(error))
        rec.log("map/robot", _arrow(rr, pose, (30, 30, 30)))
        trajectory.append(pose[:2])
        rec.log("map/trajectory", rr.LineStrips2D([trajectory], colors=[[30, 30, 30]]))
        belief = [float(v) for v in s["belief_m"]]
        # A 2-DoF belief sees along the true heading (the world's fixed one).
        view = belief if len(belief) == 3 else belief + [pose[2]]
        rec.log("belief_view", rr.Image(base.render_at(view)))
        rec.log("map/belief", _arrow(rr, view, (220, 40, 40)))
        hyps = [h for h in s.get("hypotheses", []) if h.get("finite", True)]
        if hyps:
            points = [h["belief_m"][:2] for h in hyps]
            rec.log(
                "map/hypotheses",
                rr.Points2D(points, colors=[[40, 90, 220]], radii=_hypothesis_radii(hyps)),
            )
        if s.get("ellipse_95"):
            rec.log("map/ellipse_95", rr.LineStrips2D([_ellipse(s["ellipse_95"])], colors=[[220, 40, 40]]))
        rec.log("metrics/free_energy", rr.Scalars(float(s["free_energy"]["total"])))
        if s.get("mse") is not None:
            rec.log("metrics/image_mse", rr.Scalars(float(s["mse"])))
        if s.get("hypothesis_entropy") is not None:
            rec.log("metrics/hypothesis_entropy", rr.Scalars(float(s["hypothesis_entropy"])))
        if s.get("context"):
            _log_context(rr, rec, s["context"], worlds)
        if s.get("pose_error_m") is not None:
            rec.log("metrics/pose_error_m", rr.Scalars(float(s["pose_error_m"])))
        if s.get("reward") is not None:
            rec.log("metrics/reward", rr.Scalars(float(s["reward"])))
        info = s.get("info") or {}
        if "distance" in info:
            rec.log("metrics/distance_m", rr.Scalars(float(info["distance"])))
            rec.log("metrics/heading_error_rad", rr.Scalars(float(info["heading_error"])))
            rec.log("map/goal", _arrow(rr, info["goal"], (40, 160, 40)))
    goals = [s["info"]["goal"] for s in steps if s.get("info") and "goal" in s["info"]]
    if goals:
        # The goal frame is the frame at the goal pose.
        rec.log("goal", rr.Image(base.render_at([float(v) for v in goals[0]])), static=True)
    if recording is None:
        rec.disconnect()  # writes the file's footer: the recording is complete
    return rec


#: The run files of the ``aifnav`` CLI's ``--rerun`` that
#: :func:`record_cli_run` reads.
RUN_FORMAT = "aifnav-run/1"


def record_cli_run(run: str | os.PathLike[str], path: str | os.PathLike[str]) -> None:
    """Records the run file ``run`` that ``aifnav localize|navigate|context
    --rerun`` writes (JSON: ``format``, ``world``, ``task``, ``models`` and
    the ``steps`` in the shape of :func:`aifnav.rollout`'s dicts) to the
    ``.rrd`` file ``path``, with the decoders of its model bank."""
    import json

    from aifnav import Agent
    from aifnav.envs import AifnavEnv

    with open(run, encoding="utf-8") as f:
        data = json.load(f)
    if not isinstance(data, dict) or data.get("format") != RUN_FORMAT:
        raise ValueError(f"{os.fspath(run)!r} is not an aifnav run file ({RUN_FORMAT})")
    env = AifnavEnv(world=data["world"], task=data["task"])
    agent = Agent.load(data["models"])
    log_rollout(data["steps"], env, path, agent=agent)
    env.close()


class RecordRerun(gym.Wrapper[Any, Any, Any, Any]):
    """Records every episode of an aifnav env to a Rerun recording: the
    camera frame, the goal frame (navigation), the true pose on the map,
    the reward and the goal distance, on the ``step`` and ``episode``
    timelines. ``path`` is an ``.rrd`` file; or pass ``recording``."""

    def __init__(
        self,
        env: gym.Env[Any, Any],
        path: str | os.PathLike[str] | None = None,
        *,
        recording: Any = None,
        application_id: str = "aifnav",
    ) -> None:
        super().__init__(env)
        self._rr = _rerun()
        base = _base(env)
        self._side_by_side = base.observation_layout == "side_by_side"
        if (path is None) == (recording is None):
            raise ValueError("give exactly one of path and recording")
        self._owned = recording is None
        self.recording = recording if recording is not None else open_recording(path, application_id=application_id)
        _log_area(self._rr, self.recording, base._core.area)
        self._episode = -1
        self._step = 0
        self._trajectory: list[list[float]] = []

    def _log(self, obs: Any, info: Mapping[str, Any], reward: float | None) -> None:
        rr, rec = self._rr, self.recording
        rec.set_time("episode", sequence=self._episode)
        rec.set_time("step", sequence=self._step)
        image = obs["image"] if isinstance(obs, Mapping) else obs
        if self._side_by_side:
            image = image[:, : image.shape[1] // 2]  # the camera half
        rec.log("camera", rr.Image(np.asarray(image)))
        pose = [float(v) for v in info["pose"]]
        self._trajectory.append(pose[:2])
        rec.log("map/robot", _arrow(rr, pose, (30, 30, 30)))
        rec.log("map/trajectory", rr.LineStrips2D([self._trajectory], colors=[[30, 30, 30]]))
        if reward is not None:
            rec.log("metrics/reward", rr.Scalars(float(reward)))
        if "distance" in info:
            rec.log("metrics/distance_m", rr.Scalars(float(info["distance"])))
            rec.log("metrics/heading_error_rad", rr.Scalars(float(info["heading_error"])))

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        """Resets the env and starts a new episode of the recording."""
        obs, info = self.env.reset(**kwargs)
        self._episode += 1
        self._step = 0
        self._trajectory = []
        if "goal" in info:
            goal = obs["goal"] if isinstance(obs, Mapping) else obs[:, obs.shape[1] // 2 :]
            self.recording.set_time("episode", sequence=self._episode)
            self.recording.set_time("step", sequence=0)
            self.recording.log("goal", self._rr.Image(np.asarray(goal)))
            self.recording.log("map/goal", _arrow(self._rr, info["goal"], (40, 160, 40)))
        self._log(obs, info, None)
        return obs, info

    def step(self, action: Any) -> tuple[Any, Any, bool, bool, dict[str, Any]]:
        """Steps the env and records the outcome."""
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._step += 1
        self._log(obs, info, float(reward))
        return obs, reward, terminated, truncated, info

    def close(self) -> None:
        """Completes the recording (a file given by ``path``; a ``recording``
        passed in is only flushed) and closes the env."""
        if self._owned:
            self.recording.disconnect()
        else:
            self.recording.flush()
        super().close()


def _main(argv: Sequence[str] | None = None) -> int:
    import argparse

    parser = argparse.ArgumentParser(
        prog="python -m aifnav.recording",
        description="Records a run file of the aifnav CLI (--rerun) as a Rerun recording.",
    )
    parser.add_argument("run", help="the run file (JSON) the CLI wrote")
    parser.add_argument("out", help="the .rrd file to write")
    args = parser.parse_args(argv)
    try:
        record_cli_run(args.run, args.out)
    except (OSError, ValueError, KeyError, gym.error.DependencyNotInstalled) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(_main())
