"""The bad-input matrix, Python side: one table (``CASES``) of bad
inputs to the env, vector env, world files, agent and model files, each
ending in a specific exception type and message, never a panic; after every
case the object it hit is shown to still work. ``docs/bad-input.md`` lists
the same cases (``test_docs_list_every_case``). The panic hook tests and the
fuzz-style garbage tests follow the table.
"""

from __future__ import annotations

import json
import math
import os
import struct
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import gymnasium as gym
import numpy as np
import pytest

import aifnav
from aifnav import AifnavEnv, AifnavVectorEnv

REPO = Path(__file__).resolve().parents[2]
F32 = np.float32


@dataclass
class Ctx:
    """What a case may use: a navigation env (reset), a 2-env vector env
    (reset), a fresh copy of a valid model bank, and a scratch directory."""

    env: AifnavEnv
    venv: AifnavVectorEnv
    bank: Path
    tmp: Path
    worlds: Path

    def world_file(self, name: str, content: str | bytes) -> AifnavEnv:
        path = self.tmp / name
        if isinstance(content, bytes):
            path.write_bytes(content)
        else:
            path.write_text(content)
        return AifnavEnv(world=path)

    def squares_with(self, old: str, new: str) -> str:
        text = (self.worlds / "squares.toml").read_text()
        assert old in text, old
        return text.replace(old, new, 1)


@dataclass(frozen=True)
class Case:
    """One row: the layer it feeds (and whose usability is checked after),
    the bad input in words, the expected exception and a regex of its
    message, and the call."""

    name: str
    layer: str
    input: str
    exc: type[BaseException]
    match: str
    call: Callable[[Ctx], object]


def _safetensors(path: Path) -> tuple[dict[str, Any], bytearray]:
    raw = path.read_bytes()
    (n,) = struct.unpack("<Q", raw[:8])
    return json.loads(raw[8 : 8 + n]), bytearray(raw[8 + n :])


def _write_safetensors(path: Path, header: dict[str, Any], data: bytes) -> None:
    h = json.dumps(header).encode()
    path.write_bytes(struct.pack("<Q", len(h)) + h + data)


def _nan_weight(c: Ctx) -> object:
    path = c.bank / "decoder-squares.safetensors"
    header, data = _safetensors(path)
    name = sorted(k for k in header if k != "__metadata__")[0]
    start = header[name]["data_offsets"][0]
    data[start : start + 4] = struct.pack("<f", math.nan)
    _write_safetensors(path, header, bytes(data))
    return aifnav.Agent.load(c.bank)


def _reshaped_weight(c: Ctx) -> object:
    path = c.bank / "decoder-squares.safetensors"
    header, data = _safetensors(path)
    shape = header["fc1.weight"]["shape"]
    header["fc1.weight"]["shape"] = [int(np.prod(shape))]
    _write_safetensors(path, header, bytes(data))
    return aifnav.Agent.load(c.bank)


def _edit_meta(c: Ctx, edit: Callable[[dict[str, Any]], None]) -> object:
    path = c.bank / "decoder-squares.json"
    meta = json.loads(path.read_text())
    edit(meta)
    path.write_text(json.dumps(meta))
    return aifnav.Agent.load(c.bank)


def _human_without_display(c: Ctx) -> object:
    saved = {k: os.environ.pop(k) for k in ("DISPLAY", "WAYLAND_DISPLAY") if k in os.environ}
    try:
        return AifnavEnv(render_mode="human")
    finally:
        os.environ.update(saved)


def _set(d: dict[str, Any], key: str, value: Any) -> None:
    d[key] = value


def _truncate(path: Path) -> None:
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])


def _world(c: Ctx, edit: Callable[[dict[str, Any]], None]) -> object:
    spec = json.loads(json.dumps(_SQUARES_JSON))
    edit(spec)
    return c.world_file("edited.json", json.dumps(spec))


def _squares_json() -> dict[str, Any]:
    import tomllib

    return tomllib.loads((REPO / "env" / "worlds" / "squares.toml").read_text())


_SQUARES_JSON = _squares_json()


def _huge_batch(c: Ctx) -> object:
    big = c.tmp / "big.toml"
    big.write_text(c.squares_with("output_px = [80, 80]", "output_px = [1024, 1024]"))
    return AifnavVectorEnv(num_envs=4096, world=big)


def _step_after_end() -> object:
    env = AifnavEnv(world="squares", task="navigation", action_mode="pose")
    env.reset(seed=0, options={"pose": [0.0, 0.0], "goal": [0.0, 0.5]})
    _, _, terminated, _, _ = env.step(np.array([0.0, 0.5 / 8], F32))
    assert terminated is True
    return env.step(_Z2)


def _room_step(action: list[float]) -> object:
    env = AifnavEnv(world="busy_room", action_mode="absolute")
    env.reset(seed=0)
    return env.step(np.array(action, np.float64))


def _pillar_env(c: Ctx, task: str = "localization") -> AifnavEnv:
    text = (c.worlds / "squares.toml").read_text() + (
        '\n[[objects]]\nname = "pillar"\nshape = "box"\ncenter = [2.0, 2.0, 0.5]\n'
        "size = [1.0, 1.0, 1.0]\nrgb = [10, 10, 10]\n"
    )
    path = c.tmp / "pillar.toml"
    path.write_text(text)
    return AifnavEnv(world=path, task=task)

_Z2 = np.zeros(2, F32)

CASES: list[Case] = [
    # ---- actions (AifnavEnv.step, navigation env, 2-d delta actions)
    Case("action_too_long", "action", "float32 array of shape (3,)", ValueError, r"shape \(3,\), expected \(2,\)", lambda c: c.env.step(np.zeros(3, F32))),
    Case("action_2d", "action", "2-D array (1, 2)", ValueError, r"shape \(1, 2\)", lambda c: c.env.step(np.zeros((1, 2), F32))),
    Case("action_2d_transposed", "action", "2-D array (2, 1)", ValueError, r"shape \(2, 1\), expected \(2,\)", lambda c: c.env.step(np.zeros((2, 1), F32))),
    Case("action_0d", "action", "0-d array", ValueError, r"shape \(\)", lambda c: c.env.step(np.array(0.5, F32))),
    Case("action_numpy_scalar", "action", "numpy float32 scalar", TypeError, "float32", lambda c: c.env.step(np.float32(0.5))),
    Case("action_python_float", "action", "a Python float", TypeError, "float", lambda c: c.env.step(0.5)),
    Case("action_list_too_long", "action", "list of 3 floats", ValueError, "3 components", lambda c: c.env.step([0.1, 0.2, 0.3])),
    Case("action_nested_list", "action", "list of lists `[[0, 0]]`", TypeError, "component 0 is not a real number", lambda c: c.env.step([[0.0, 0.0]])),
    Case("action_nan", "action", "float32 `[nan, 0]`", ValueError, "not finite", lambda c: c.env.step(np.array([np.nan, 0.0], F32))),
    Case("action_inf_float64", "action", "float64 `[0, inf]`", ValueError, "not finite", lambda c: c.env.step(np.array([0.0, np.inf]))),
    Case("action_huge", "action", "float64 `[1e300, 0]`", ValueError, r"outside \[-1, 1\]", lambda c: c.env.step(np.array([1e300, 0.0]))),
    Case("action_out_of_range_list", "action", "list `[1.5, 0]`", ValueError, r"outside \[-1, 1\]", lambda c: c.env.step([1.5, 0.0])),
    Case("action_huge_int_array", "action", "int64 array `[10**18, 0]`", ValueError, r"outside \[-1, 1\]", lambda c: c.env.step(np.array([10**18, 0]))),
    Case("action_big_int_list", "action", "list `[2**70, 0]`", ValueError, r"outside \[-1, 1\]", lambda c: c.env.step([2**70, 0])),
    Case("action_strings", "action", "array of strings", TypeError, "dtype", lambda c: c.env.step(np.array(["a", "b"]))),
    Case("action_bool_array", "action", "bool array", TypeError, "dtype", lambda c: c.env.step(np.array([True, False]))),
    Case("action_complex", "action", "complex array", TypeError, "dtype", lambda c: c.env.step(np.array([1 + 2j, 0j]))),
    Case("action_object_array", "action", "object array with None", TypeError, "dtype", lambda c: c.env.step(np.array([0.1, None], dtype=object))),
    Case("action_str", "action", "the string `'ab'`", TypeError, "str", lambda c: c.env.step("ab")),
    Case("action_bytes", "action", "`b'ab'`", TypeError, "bytes", lambda c: c.env.step(b"ab")),
    Case("action_none", "action", "`None`", TypeError, "NoneType", lambda c: c.env.step(None)),
    Case("action_dict", "action", "a dict", TypeError, "dict", lambda c: c.env.step({"x": 0.0})),
    Case("action_list_with_str", "action", "list `[0.1, 'x']`", TypeError, "component 1", lambda c: c.env.step([0.1, "x"])),
    Case("action_list_with_bool", "action", "list `[True, 0]`", TypeError, "bool", lambda c: c.env.step([True, 0.0])),
    Case("step_before_reset", "action", "`step` before `reset`", RuntimeError, "call reset before step", lambda c: AifnavEnv().step(_Z2)),
    Case("step_after_end", "action", "`step` after the episode terminated", RuntimeError, "call reset", lambda c: _step_after_end()),
    # ---- vector env
    Case("vector_wrong_rows", "vector", "(3, 2) batch for 2 envs", ValueError, r"shape \(3, 2\), expected \(2, 2\)", lambda c: c.venv.step(np.zeros((3, 2), F32))),
    Case("vector_nan_row", "vector", "NaN in env 1's row", ValueError, "env 1", lambda c: c.venv.step(np.array([[0.5, 0.5], [np.nan, 0.0]], F32))),
    Case("vector_short_list", "vector", "list of 1 row for 2 envs", ValueError, "1 rows", lambda c: c.venv.step([[0.0, 0.0]])),
    Case("vector_bool_batch", "vector", "bool batch", TypeError, "dtype", lambda c: c.venv.step(np.zeros((2, 2), bool))),
    Case("vector_flat", "vector", "flat (4,) array for 2 x 2", ValueError, r"shape \(4,\), expected \(2, 2\)", lambda c: c.venv.step(np.zeros(4, F32))),
    Case("vector_reset_options", "vector", "reset options on the native vector env", ValueError, "takes no reset options", lambda c: c.venv.reset(options={"pose": [0, 0]})),
    Case("vector_step_before_reset", "vector", "`step` before `reset`", RuntimeError, "reset", lambda c: AifnavVectorEnv(num_envs=2).step(np.zeros((2, 2), F32))),
    Case("vector_num_envs_zero", "vector", "`num_envs=0`", ValueError, "num_envs", lambda c: AifnavVectorEnv(num_envs=0)),
    Case("vector_num_envs_float", "vector", "`num_envs=2.0`", TypeError, "num_envs", lambda c: AifnavVectorEnv(num_envs=2.0)),  # type: ignore[arg-type]
    Case("vector_num_envs_huge", "vector", "`num_envs=MAX_NUM_ENVS + 1`", ValueError, "num_envs", lambda c: AifnavVectorEnv(num_envs=aifnav._core.MAX_NUM_ENVS + 1)),
    Case("vector_batch_too_big", "vector", "4096 envs of 1024x1024 frames", ValueError, "bytes per batch", _huge_batch),
    # ---- reset options (AifnavEnv.reset, navigation env)
    Case("reset_unknown_key", "reset", "`options={'start': ...}`", ValueError, "unknown reset option.*'start'", lambda c: c.env.reset(seed=1, options={"start": [0, 0]})),
    Case("reset_seed_as_option", "reset", "`options={'pose': ..., 'seed': 3}`", ValueError, "'seed'", lambda c: c.env.reset(seed=1, options={"pose": [0, 0], "seed": 3})),
    Case("reset_options_not_dict", "reset", "options as a list of pairs", TypeError, "options must be a dict", lambda c: c.env.reset(seed=1, options=[("pose", [0, 0])])),  # type: ignore[arg-type]
    Case("reset_pose_outside", "reset", "pose (50, 0)", ValueError, "outside the robot area", lambda c: c.env.reset(seed=1, options={"pose": [50.0, 0.0]})),
    Case("reset_pose_in_object", "reset", "pose inside a pillar", ValueError, "overlaps object `pillar`", lambda c: _pillar_env(c).reset(options={"pose": [2.0, 2.0]})),
    Case("reset_pose_nan", "reset", "pose (0, nan)", ValueError, "non-finite", lambda c: c.env.reset(seed=1, options={"pose": [0.0, np.nan]})),
    Case("reset_pose_short", "reset", "pose of 1 number", ValueError, "2 .* or 3", lambda c: c.env.reset(seed=1, options={"pose": [0.0]})),
    Case("reset_pose_long", "reset", "pose of 4 numbers", ValueError, "2 .* or 3", lambda c: c.env.reset(seed=1, options={"pose": [0.0, 1.0, 2.0, 3.0]})),
    Case("reset_pose_str", "reset", "pose `'origin'`", TypeError, "pose", lambda c: c.env.reset(seed=1, options={"pose": "origin"})),
    Case("reset_pose_with_str", "reset", "pose `[0, 'y']`", TypeError, "pose", lambda c: c.env.reset(seed=1, options={"pose": [0.0, "y"]})),
    Case("reset_pose_dict", "reset", "pose `{'x': 0}`", TypeError, "pose must be a numpy array or a sequence", lambda c: c.env.reset(seed=1, options={"pose": {"x": 0.0, "y": 0.0}})),
    Case("reset_pose_2d", "reset", "pose as a (1, 2) array", ValueError, "expected a 1-d array", lambda c: c.env.reset(seed=1, options={"pose": np.zeros((1, 2))})),
    Case("reset_goal_outside", "reset", "goal (90, 0)", ValueError, "outside", lambda c: c.env.reset(seed=1, options={"goal": [90.0, 0.0]})),
    Case("reset_goal_in_object", "reset", "goal inside a pillar", ValueError, "pillar", lambda c: _pillar_env(c, "navigation").reset(options={"goal": [2.2, 1.9]})),
    Case("reset_goal_localization", "reset", "a goal for a localization env", ValueError, "navigation", lambda c: AifnavEnv().reset(options={"goal": [0.0, 0.0]})),
    Case("reset_seed_str", "reset", "`seed='zero'`", gym.error.Error, "Seed must be a python integer", lambda c: c.env.reset(seed="zero")),  # type: ignore[arg-type]
    Case("render_at_nan", "reset", "`render_at([nan, 0])`", ValueError, "non-finite", lambda c: c.env.render_at([np.nan, 0.0])),
    # ---- constructor arguments
    Case("arg_task", "constructor", "`task='flying'`", ValueError, "task", lambda c: AifnavEnv(task="flying")),
    Case("arg_task_type", "constructor", "`task=3`", TypeError, "task", lambda c: AifnavEnv(task=3)),
    Case("arg_action_mode", "constructor", "`action_mode='teleport'`", ValueError, "action_mode = 'teleport': expected one of 'delta', 'absolute'", lambda c: AifnavEnv(action_mode="teleport")),
    Case("arg_quality", "constructor", "`quality='ultra'`", ValueError, "quality", lambda c: AifnavEnv(quality="ultra")),
    Case("arg_max_step_negative", "constructor", "`max_step=-1`", ValueError, "max_step", lambda c: AifnavEnv(max_step=-1.0)),
    Case("arg_max_step_nan", "constructor", "`max_step=nan`", ValueError, "max_step", lambda c: AifnavEnv(max_step=math.nan)),
    Case("arg_max_step_str", "constructor", "`max_step='far'`", TypeError, "max_step", lambda c: AifnavEnv(max_step="far")),
    Case("arg_success_radius_zero", "constructor", "`success_radius=0`", ValueError, "success_radius", lambda c: AifnavEnv(success_radius=0)),
    Case("arg_max_turn_bool", "constructor", "`max_turn=True`", TypeError, "max_turn", lambda c: AifnavEnv(max_turn=True)),
    Case("arg_turn_str", "constructor", "`turn='yes'`", TypeError, "turn", lambda c: AifnavEnv(turn="yes")),
    Case("arg_turn_with_drive", "constructor", "`turn=True, action_mode='drive'`", ValueError, "drive actions always turn", lambda c: AifnavEnv(turn=True, action_mode="drive")),
    Case("arg_heading_tolerance", "constructor", "`heading_tolerance=4.0`", ValueError, "heading_tolerance", lambda c: AifnavEnv(heading_tolerance=4.0)),
    Case("reset_heading_out_of_range", "reset", "`options={'pose': [0, 0, 4.0]}` in a room", ValueError, "heading 4 is outside", lambda c: AifnavEnv(world="busy_room").reset(options={"pose": [0.0, 0.0, 4.0]})),
    Case("action_heading_nan", "action", "absolute action `[0, 0, NaN]` in a room", ValueError, "not finite", lambda c: _room_step([0.0, 0.0, float("nan")])),
    Case("arg_max_episode_steps_zero", "constructor", "`max_episode_steps=0`", ValueError, "max_episode_steps", lambda c: AifnavEnv(max_episode_steps=0)),
    Case("arg_max_episode_steps_float", "constructor", "`max_episode_steps=2.5`", TypeError, "max_episode_steps", lambda c: AifnavEnv(max_episode_steps=2.5)),
    Case("arg_render_human", "constructor", "`render_mode='human'` without a display", RuntimeError, "no display .* use render_mode='rgb_array'", _human_without_display),
    Case("arg_render_human_vector", "constructor", "`render_mode='human'` on the native vector env", ValueError, "expected None or 'rgb_array'", lambda c: AifnavVectorEnv(render_mode="human")),
    Case("arg_layout", "constructor", "`observation_layout='stacked'`", ValueError, "observation_layout = 'stacked': expected one of 'dict', 'side_by_side'", lambda c: AifnavEnv(task="navigation", observation_layout="stacked")),
    Case("arg_layout_localization", "constructor", "`observation_layout='side_by_side'` without a goal", ValueError, "needs a navigation env", lambda c: AifnavEnv(observation_layout="side_by_side")),
    Case("arg_render_ansi", "constructor", "`render_mode='ansi'`", ValueError, "render_mode", lambda c: AifnavEnv(render_mode="ansi")),
    Case("arg_render_scale_zero", "constructor", "`render_scale=0`", ValueError, "render_scale", lambda c: AifnavEnv(render_scale=0)),
    Case("arg_render_scale_huge", "constructor", "`render_scale=1000`", ValueError, "render_scale", lambda c: AifnavEnv(render_scale=1000)),
    Case("arg_world_none", "constructor", "`world=None`", TypeError, "world is required", lambda c: AifnavEnv(world=None)),
    Case("arg_world_int", "constructor", "`world=42`", TypeError, "world", lambda c: AifnavEnv(world=42)),
    Case("arg_unknown", "constructor", "`colour='red'`", TypeError, "colour", lambda c: AifnavEnv(colour="red")),  # type: ignore[call-arg]
    Case("arg_world_v0_without_world", "constructor", "`gym.make('aifnav/World-v0')`", TypeError, "world is required", lambda c: gym.make("aifnav/World-v0")),
    # ---- world files
    Case("world_missing", "world file", "a path that does not exist", FileNotFoundError, "nowhere.toml", lambda c: AifnavEnv(world=c.tmp / "nowhere.toml")),
    Case("world_misspelt_builtin", "world file", "`world='sqares'`", FileNotFoundError, "built-in worlds are squares, circles, two_walls", lambda c: AifnavEnv(world="sqares")),
    Case("world_directory", "world file", "a directory", OSError, "Is a directory", lambda c: AifnavEnv(world=str(c.tmp))),
    Case("world_garbage", "world file", "`this is = = not toml`", ValueError, "garbage.toml", lambda c: c.world_file("garbage.toml", "this is = = not toml")),
    Case("world_empty", "world file", "an empty file", ValueError, "missing field", lambda c: c.world_file("empty.toml", "")),
    Case("world_truncated", "world file", "squares.toml cut to 300 bytes", ValueError, "truncated.toml", lambda c: c.world_file("truncated.toml", (c.worlds / "squares.toml").read_bytes()[:300])),
    Case("world_unknown_field", "world file", "top-level `colour = 3`", ValueError, "unknown field `colour`", lambda c: c.world_file("unknown.toml", "colour = 3\n" + (c.worlds / "squares.toml").read_text())),
    Case("world_json_wrong_type", "world file", "JSON `{'name': 3}`", ValueError, "negative.json", lambda c: c.world_file("negative.json", '{"name": 3}')),
    Case("world_negative_size", "world file", "an object of size `[1, -1, 1]`", ValueError, r"objects\[0\].size`: -1 must be > 0", lambda c: _world(c, lambda s: _set(s["objects"][0], "size", [1.0, -1.0, 1.0]))),
    Case("world_nan_coordinate", "world file", "an object centre with NaN (TOML `nan`)", ValueError, r"objects\[0\].center`: NaN", lambda c: c.world_file("nan.toml", c.squares_with("center = [6.56483,", "center = [nan,"))),
    Case("world_zero_objects", "world file", "`objects = []`", ValueError, "at least one object", lambda c: _world(c, lambda s: _set(s, "objects", []))),
    Case("world_too_many_objects", "world file", "5,000 objects", ValueError, "5000 objects exceed the limit of 4096", lambda c: _world(c, lambda s: _set(s, "objects", s["objects"][:1] * 5000))),
    Case("world_huge_file", "world file", "a 5 MiB file", ValueError, "exceeds the limit of 4194304 bytes", lambda c: c.world_file("huge.toml", b"#" * (5 << 20))),
    Case("world_not_utf8", "world file", "bytes `ff fe 00`", ValueError, "UTF-8", lambda c: c.world_file("binary.toml", b"\xff\xfe\x00 not text")),
    Case("world_huge_class", "world file", "`class_index = 10**9`", ValueError, "exceeds the limit of 1023", lambda c: _world(c, lambda s: _set(s, "class_index", 10**9))),
    # ---- agent parameters and inputs (aifnav.Agent on an untrained bank)
    Case("agent_dt_zero", "agent", "`dt=0`", ValueError, "dt must be finite and > 0, got 0", lambda c: aifnav.Agent.load(c.bank, dt=0.0)),
    Case("agent_sigma_mu_nan", "agent", "`sigma_mu=nan`", ValueError, "finite", lambda c: aifnav.Agent.load(c.bank, sigma_mu=math.nan)),
    Case("agent_sigma_o_zero", "agent", "`sigma_o=0`", ValueError, "sigma_o must be finite and > 0", lambda c: aifnav.Agent.load(c.bank, sigma_o=0)),
    Case("agent_efe_candidates_empty", "agent", "`mode='global', action_mode='delta', policy={'rule': 'expected_free_energy', 'candidates': []}`", ValueError, "the candidate set is empty", lambda c: aifnav.Agent.load(c.bank, mode="global", action_mode="delta", policy={"rule": "expected_free_energy", "candidates": []})),
    Case("agent_efe_horizon_zero", "agent", "`policy={'rule': 'expected_free_energy', 'horizon': 0}`", ValueError, "horizon = 0 is outside the supported depths 1..=3", lambda c: aifnav.Agent.load(c.bank, mode="global", action_mode="delta", policy={"rule": "expected_free_energy", "horizon": 0})),
    Case("agent_efe_horizon_too_deep", "agent", "`policy={'rule': 'expected_free_energy', 'horizon': 4}`", ValueError, "horizon = 4 is outside the supported depths 1..=3", lambda c: aifnav.Agent.load(c.bank, mode="global", action_mode="delta", policy={"rule": "expected_free_energy", "horizon": 4})),
    Case("agent_efe_candidate_nan", "agent", "a candidate `[nan, 0]`", ValueError, "finite", lambda c: aifnav.Agent.load(c.bank, mode="global", action_mode="delta", policy={"rule": "expected_free_energy", "candidates": [[math.nan, 0.0]]})),
    Case("agent_evidence_without_calibration_file", "agent", "`context='evidence'` on a bank with no `calibration-<world>.json`", ValueError, "the evidence context rule needs each decoder's calibration with its fit statistics \\(fit_mse\\); context 0 has none", lambda c: aifnav.Agent.load(c.bank, mode="global", context="evidence")),
    Case("agent_evidence_corrupt_calibration_file", "agent", "`context='evidence'` with `calibration-squares.json` = `{not json`", ValueError, "calibration-squares.json: not a calibration file", lambda c: ((c.bank / "calibration-squares.json").write_text("{not json"), aifnav.Agent.load(c.bank, mode="global", context="evidence"))),
    Case("agent_policy_unknown", "agent", "`policy='greedy'`", ValueError, "^policy.rule: unknown value 'greedy', expected one of 'auto', 'expected_free_energy', 'scripted_moves'$", lambda c: aifnav.Agent.load(c.bank, mode="global", policy="greedy")),
    Case("agent_hypotheses_zero", "agent", "`mode='global', global={'hypotheses': 0}` (K = 0)", ValueError, "global.hypotheses must be >= 1", lambda c: aifnav.Agent.load(c.bank, mode="global", **{"global": {"hypotheses": 0}})),
    Case("agent_lm_steps_per_frame_zero", "agent", "`mode='global', lm_steps_per_frame=0`", ValueError, "global.lm_steps_per_frame must be in 1..=100, got 0", lambda c: aifnav.Agent.load(c.bank, mode="global", lm_steps_per_frame=0)),
    Case("agent_hypothesis_filter_memory_out_of_range", "agent", "`hypothesis_filter={'memory': 2.0}`", ValueError, "hypothesis_filter.memory out of range: 2", lambda c: aifnav.Agent.load(c.bank, mode="global", hypothesis_filter={"memory": 2.0})),
    Case("agent_hypothesis_filter_unknown_field", "agent", "`hypothesis_filter={'memry': 0.5}`", ValueError, "hypothesis_filter.memry: unknown key 'memry', expected one of 'memory', 'motion_sd_m', 'motion_sd_rad', 'uniform_share'", lambda c: aifnav.Agent.load(c.bank, mode="global", hypothesis_filter={"memry": 0.5})),
    Case("agent_hypotheses_huge", "agent", "`global={'hypotheses': 10**12}`", ValueError, "exceeds the limit of 65536", lambda c: aifnav.Agent.load(c.bank, mode="global", **{"global": {"hypotheses": 10**12}})),
    Case("agent_jacobian_unknown", "agent", "`global={'jacobian': 'bf16'}`", ValueError, "global.jacobian: unknown value 'bf16', expected 'f32' or 'auto'", lambda c: aifnav.Agent.load(c.bank, mode="global", **{"global": {"jacobian": "bf16"}})),
    Case("agent_jacobian_keyword_unknown", "agent", "`jacobian='bf16'` (a keyword)", ValueError, "^jacobian: unknown value 'bf16', expected 'f32' or 'auto'$", lambda c: aifnav.Agent.load(c.bank, mode="global", jacobian="bf16")),
    Case("agent_hypotheses_str", "agent", "`hypotheses='16'`", TypeError, "^hypotheses: got str \"16\", expected a non-negative int$", lambda c: aifnav.Agent.load(c.bank, mode="global", hypotheses="16")),
    Case("agent_hypotheses_float", "agent", "`hypotheses=16.5`", TypeError, "^hypotheses: got float 16.5, expected a non-negative int$", lambda c: aifnav.Agent.load(c.bank, hypotheses=16.5)),
    Case("agent_predict_context_missing", "agent", "`agent.predict([0, 0], context=7)` (a bank of one)", ValueError, "context 7 is not in the bank: its contexts are 0 to 0", lambda c: aifnav.Agent.load(c.bank).predict([0.0, 0.0], context=7)),
    Case("agent_predict_pose_nan", "agent", "`agent.predict([nan, 0])`", ValueError, "must be finite", lambda c: aifnav.Agent.load(c.bank).predict([math.nan, 0.0])),
    Case("agent_predict_pose_length", "agent", "`agent.predict([0, 0, 0, 0])`", ValueError, "pose must be \\[x, y\\]", lambda c: aifnav.Agent.load(c.bank).predict([0.0, 0.0, 0.0, 0.0])),
    Case("agent_unknown_parameter", "agent", "`sigma=1` (no such parameter)", ValueError, "unknown agent parameter \"sigma\"; the parameters are ", lambda c: aifnav.Agent.load(c.bank, sigma=1)),
    Case("agent_global_not_dict", "agent", "`global=16`", TypeError, "global must be a dict", lambda c: aifnav.Agent.load(c.bank, **{"global": 16})),
    Case("agent_mode_unknown", "agent", "`mode='fast'`", ValueError, "^mode: unknown value 'fast', expected 'thesis' or 'global'$", lambda c: aifnav.Agent.load(c.bank, mode="fast")),
    Case("agent_action_bounds_short", "agent", "`action_bounds=[0]`", ValueError, "^action_bounds: wrong length 1, expected an array of length 2$", lambda c: aifnav.Agent.load(c.bank, action_bounds=[0.0])),
    Case("agent_load_other_file", "agent", "`Agent.load(<a decoder's JSON file>)`", ValueError, "is a file: Agent.load takes a model bank directory", lambda c: aifnav.Agent.load(c.bank / "decoder-squares.json")),
    Case("agent_load_missing_dir", "agent", "`Agent.load('no/such/dir')`", FileNotFoundError, "does not exist .*runs/quick/models", lambda c: aifnav.Agent.load(c.tmp / "no" / "such")),
    Case("agent_reset_far_outside", "agent", "`reset([1e9, 0])`", ValueError, "area extents outside the area", lambda c: aifnav.Agent.load(c.bank).reset([1e9, 0.0])),
    Case("agent_obs_float", "agent", "a float32 frame", TypeError, "dtype float32", lambda c: aifnav.Agent.load(c.bank).step(np.zeros((80, 80, 3), F32))),
    Case("agent_obs_none", "agent", "`step(None)`", TypeError, "uint8 numpy array", lambda c: aifnav.Agent.load(c.bank).step(None)),
    # ---- model files (aifnav.Agent.load)
    Case("model_weights_truncated", "model file", "decoder weights cut to half", ValueError, "not a valid safetensors file", lambda c: (_truncate(c.bank / "decoder-squares.safetensors"), aifnav.Agent.load(c.bank))),
    Case("model_weights_wrong_shape", "model file", "`fc1.weight` stored flat", ValueError, "has shape", _reshaped_weight),
    Case("model_weights_nan", "model file", "a NaN weight", ValueError, "non-finite values", _nan_weight),
    Case("model_meta_corrupt", "model file", "decoder JSON = `{ not json`", ValueError, "bad metadata", lambda c: ((c.bank / "decoder-squares.json").write_text("{ not json"), aifnav.Agent.load(c.bank))),
    Case("model_meta_other_world", "model file", "decoder JSON naming another world", ValueError, "the JSON metadata says `mars`", lambda c: _edit_meta(c, lambda m: _set(m["worlds"][0], "name", "mars"))),
    Case("model_meta_other_architecture", "model file", "decoder JSON of another architecture", ValueError, "is not this build's", lambda c: _edit_meta(c, lambda m: _set(m, "architecture", "resnet-50"))),
    Case("model_meta_missing", "model file", "no decoder JSON", FileNotFoundError, "decoder-squares.json", lambda c: ((c.bank / "decoder-squares.json").unlink(), aifnav.Agent.load(c.bank))),
]


@pytest.fixture(scope="module")
def bank_template(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("bank")
    aifnav._core.write_untrained_bank(path, ["squares"], classifier=False, seed=3)
    return path


@pytest.fixture
def ctx(tmp_path: Path, worlds_dir: Path, bank_template: Path) -> Ctx:
    bank = tmp_path / "bank"
    bank.mkdir()
    for f in bank_template.iterdir():
        (bank / f.name).write_bytes(f.read_bytes())
    env = AifnavEnv(world="squares", task="navigation")
    env.reset(seed=0)
    venv = AifnavVectorEnv(num_envs=2)
    venv.reset(seed=0)
    return Ctx(env=env, venv=venv, bank=bank, tmp=tmp_path, worlds=worlds_dir)


def _still_usable(c: Ctx, layer: str, template: Path) -> None:
    """The object the case hit (or its kind) works afterwards."""
    if layer in ("action", "reset", "constructor", "world file"):
        _, info = c.env.reset(seed=1)
        _, _, _, _, info = c.env.step(_Z2)
        assert info["step"] == 1
        assert AifnavEnv(world=c.worlds / "circles.toml").reset(seed=0)[1]["world"] == "circles"
    elif layer == "vector":
        _, before = c.venv.reset(seed=0)
        _, _, _, _, after = c.venv.step([[0.0, 0.0], [0.0, 0.0]])
        assert np.array_equal(after["pose"], before["pose"]) and list(after["step"]) == [1, 1]
    elif layer in ("agent", "model file"):
        agent = aifnav.Agent.load(template)
        agent.reset([0.0, 0.0])
        assert agent.step(np.zeros((80, 80, 3), np.uint8))["health"]["nonfinite_hypotheses"] == []
    else:
        raise AssertionError(f"unknown layer {layer}")


@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_bad_input(case: Case, ctx: Ctx, bank_template: Path) -> None:
    with pytest.raises(case.exc, match=case.match):
        case.call(ctx)
    _still_usable(ctx, case.layer, bank_template)


def test_case_names_are_unique_and_enough() -> None:
    names = [c.name for c in CASES]
    assert len(set(names)) == len(names)
    assert len(CASES) >= 30


def _doc_row(c: Case) -> str:
    return f"| `{c.name}` | {c.layer} | {c.input} | `{c.exc.__name__}` | `` {c.match} `` |"


def test_docs_list_every_case() -> None:
    doc = (REPO / "docs" / "bad-input.md").read_text()
    missing = [_doc_row(c) for c in CASES if _doc_row(c) not in doc]
    assert not missing, "docs/bad-input.md lacks these rows:\n" + "\n".join(missing)


# ---- accepted inputs (not errors)


def test_other_real_dtypes_and_sequences_are_accepted(ctx: Ctx) -> None:
    for action in (np.zeros(2, np.float64), np.zeros(2, np.int8), np.zeros(2, np.float16), (0, 0.0), [0.0, 0.0]):
        ctx.env.step(action)
    ctx.env.step(np.zeros((2, 2), F32)[:, 0])  # strided
    ctx.env.step(np.zeros(2, np.dtype(">f8")))  # non-native byte order


# ---- panics at the FFI boundary


def test_a_guarded_panic_is_an_internal_error() -> None:
    assert issubclass(aifnav._core.InternalError, RuntimeError)
    with pytest.raises(aifnav._core.InternalError, match="boom"):
        aifnav._core._debug_panic("boom")


def test_an_unguarded_panic_is_pyo3s_panic_exception() -> None:
    """pyo3's own conversion: a BaseException, not an Exception."""
    with pytest.raises(BaseException) as info:
        aifnav._core._debug_panic("raw", guarded=False)
    assert type(info.value).__name__ == "PanicException"
    assert not isinstance(info.value, Exception)
    AifnavEnv().reset(seed=0)  # the interpreter and the extension carry on


def test_a_panic_inside_an_env_breaks_it_until_reset() -> None:
    env = AifnavEnv(task="navigation")
    other = AifnavEnv()
    env.reset(seed=0)
    other.reset(seed=0)
    with pytest.raises(aifnav._core.InternalError, match="deliberate panic"):
        env._core._debug_panic()
    with pytest.raises(aifnav._core.InternalError, match="call reset"):
        env.step(_Z2)
    with pytest.raises(RuntimeError, match="call reset"):
        env.render_at([0.0, 0.0])
    other.step(_Z2)  # other envs are unaffected
    _, info = env.reset(seed=0)
    _, _, _, _, info = env.step(_Z2)
    assert info["step"] == 1


# ---- garbage (fuzz-style): only ordinary exceptions


def test_random_garbage_never_panics() -> None:
    """Junk into every entry point: only ordinary exceptions come out (a Rust
    panic would surface as PanicException, which `except Exception` does not
    catch, or as InternalError, which this test refuses)."""
    rng = np.random.default_rng(0)
    junk: list[Any] = [
        None, "", "x", b"\x00", 1e308, -1e308, 2**70, -(2**70), [], [[]], {}, object(),
        np.empty((0,)), np.full(2, 1e30), np.full(2, -1e-300), np.array([2**63], np.uint64),
        [float("nan")] * 2, [1e400, 0], np.zeros((2, 2, 2)), rng.normal(size=2) * 1e6,
    ]
    env = AifnavEnv(task="navigation")
    venv = AifnavVectorEnv(num_envs=2, task="navigation")
    env.reset(seed=0)
    venv.reset(seed=0)
    calls = [
        env.step,
        venv.step,
        env.render_at,
        lambda x: env.reset(options={"pose": x}),
        lambda x: env.reset(options={"goal": x}),
        lambda x: AifnavEnv(world=x),
        lambda x: AifnavEnv(max_step=x),
        lambda x: AifnavEnv(max_episode_steps=x),
        lambda x: AifnavVectorEnv(num_envs=x),
        lambda x: aifnav._core.CoreEnv(max_episode_steps=x),
        lambda x: aifnav._core.CoreEnv().reset(x),
    ]
    raised = 0
    for call in calls:
        for x in junk:
            try:
                call(x)
            except aifnav._core.InternalError:
                raise
            except (ValueError, TypeError, OverflowError, RuntimeError, OSError):
                raised += 1
    assert raised > len(calls) * len(junk) // 2
    env.reset(seed=0)
    env.step([0.0, 0.0])


def test_a_kernel_choice_the_cpu_lacks_fails_the_import_not_the_process() -> None:
    """``AIFNAV_KERNELS`` asking for an unknown copy, or for one beyond this
    CPU, makes ``import aifnav`` raise a ValueError naming it (checked in a
    fresh interpreter: the choice is read once per process), never an
    illegal instruction; a copy within the CPU imports and steps."""
    import subprocess
    import sys

    def run(value: str) -> subprocess.CompletedProcess[str]:
        code = "import aifnav; e = aifnav.AifnavEnv(); e.reset(seed=0); e.step([0.0, 0.0])"
        return subprocess.run(
            [sys.executable, "-c", code],
            env={**os.environ, "AIFNAV_KERNELS": value},
            capture_output=True,
            text=True,
            timeout=120,
        )

    bad = run("sse9")
    assert bad.returncode == 1, bad.stderr
    assert "ValueError" in bad.stderr and "expected auto, amx, avx512, avx2 or generic" in bad.stderr
    assert run("generic").returncode == 0
    flags = Path("/proc/cpuinfo").read_text() if Path("/proc/cpuinfo").exists() else ""
    if " amx_tile" not in flags and " amx_bf16" not in flags:
        beyond = run("amx")
        assert beyond.returncode == 1, beyond.stderr
        assert "this CPU has no amx" in beyond.stderr
