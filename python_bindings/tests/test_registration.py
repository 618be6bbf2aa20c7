"""Registration, spaces, metadata and packaging."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces
from gymnasium.vector import AutoresetMode

import aifnav
from conftest import MAKE_KWARGS

EXPECTED = {
    "aifnav/Squares-v0": ("squares", False),
    "aifnav/Circles-v0": ("circles", False),
    "aifnav/TwoWalls-v0": ("two_walls", False),
    "aifnav/SquaresNav-v0": ("squares", True),
    "aifnav/CirclesNav-v0": ("circles", True),
    "aifnav/BusyRoom-v0": ("busy_room", False),
    "aifnav/SparseRoom-v0": ("sparse_room", False),
    "aifnav/BusyRoomNav-v0": ("busy_room", True),
    "aifnav/SparseRoomNav-v0": ("sparse_room", True),
    "aifnav/Stripes-v0": ("stripes", False),
    "aifnav/StripesNav-v0": ("stripes", True),
    "aifnav/AliasedWall-v0": ("aliased_wall", False),
    "aifnav/AliasedWallNav-v0": ("aliased_wall", True),
    "aifnav/MarkedWall-v0": ("marked_wall", False),
    "aifnav/MarkedWallNav-v0": ("marked_wall", True),
    "aifnav/World-v0": ("circles", False),
}


def test_every_id_is_registered_with_100_steps() -> None:
    assert set(aifnav.ENV_IDS) == set(EXPECTED)
    for env_id in EXPECTED:
        spec = gym.spec(env_id)
        assert spec.max_episode_steps == 100
        assert spec.vector_entry_point == "aifnav.envs:AifnavVectorEnv"


def test_spaces_and_metadata(env_id: str) -> None:
    env = gym.make(env_id, **MAKE_KWARGS[env_id])
    world, nav = EXPECTED[env_id]
    image = spaces.Box(0, 255, (80, 80, 3), np.uint8)
    if nav:
        assert env.observation_space == spaces.Dict({"image": image, "goal": image})
    else:
        assert env.observation_space == image
    assert env.action_space == spaces.Box(-1, 1, (2,), np.float32)
    assert env.metadata["render_fps"] == 30
    assert env.metadata["render_modes"] == ["rgb_array", "human"]
    obs, info = env.reset(seed=0)
    assert info["world"] == world
    assert set(info) >= {"pose", "world", "world_class", "step", "blocked"}
    assert ("goal" in info) == nav and ("distance" in info) == nav
    assert isinstance(obs, dict) == nav
    env.close()


def test_turn_adds_an_action_component_and_pose_mode_keeps_two() -> None:
    env = gym.make("aifnav/Squares-v0", turn=True)
    assert env.action_space.shape == (3,)
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.array([0.0, 0.0, 1.0], np.float32))
    assert info["pose"][2] == pytest.approx(np.pi / 2 + np.pi / 4)
    assert gym.make("aifnav/Squares-v0", action_mode="pose").action_space.shape == (2,)


def test_rooms_drive_and_their_pose_actions_carry_the_heading() -> None:
    env = gym.make("aifnav/BusyRoomNav-v0")
    assert env.unwrapped.config["action_mode"] == "drive"
    obs, info = env.reset(seed=0)
    yaw = info["pose"][2]
    assert -np.pi <= yaw < np.pi and 0.0 <= info["heading_error"] <= np.pi
    # A quarter of max_turn, no forward motion: only the heading changes.
    _, reward, _, _, info2 = env.step(np.array([0.0, 0.25], np.float32))
    turned = (info2["pose"][2] - yaw + np.pi) % (2 * np.pi) - np.pi
    assert turned == pytest.approx(np.pi / 16)
    assert np.allclose(info2["pose"][:2], info["pose"][:2])
    assert info2["is_success"] is False
    pose_env = gym.make("aifnav/SparseRoom-v0", action_mode="absolute")
    assert pose_env.action_space.shape == (3,)
    pose_env.reset(seed=0)
    _, _, _, _, info = pose_env.step(np.array([0.0, 0.0, 0.5], np.float32))
    assert info["pose"] == pytest.approx([0.0, 0.0, np.pi / 2])


def test_make_with_module_prefix_imports_aifnav_itself() -> None:
    code = (
        "import sys, gymnasium as gym\n"
        "assert 'aifnav' not in sys.modules\n"
        "env = gym.make('aifnav:aifnav/Squares-v0')\n"
        "obs, info = env.reset(seed=1)\n"
        "print(obs.shape, info['world'])\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "(80, 80, 3) squares"


def test_vector_entry_point_builds_the_native_vector_env() -> None:
    envs = gym.make_vec("aifnav/SquaresNav-v0", num_envs=3, vectorization_mode="vector_entry_point")
    assert isinstance(envs.unwrapped, aifnav.AifnavVectorEnv)
    assert envs.metadata["autoreset_mode"] is AutoresetMode.NEXT_STEP
    assert envs.num_envs == 3
    assert envs.single_action_space == spaces.Box(-1, 1, (2,), np.float32)
    assert envs.action_space.shape == (3, 2)
    assert envs.observation_space["image"].shape == (3, 80, 80, 3)
    assert envs.unwrapped.config["max_episode_steps"] == 100
    obs, _ = envs.reset(seed=0)
    assert obs["image"].flags.c_contiguous and obs["image"].shape == (3, 80, 80, 3)
    envs.close()


def test_register_is_idempotent() -> None:
    aifnav.register_envs()
    assert gym.spec("aifnav/Squares-v0").kwargs == {"world": "squares", "task": "localization"}


def test_package_ships_type_information() -> None:
    pkg = Path(aifnav.__file__).parent
    assert (pkg / "py.typed").exists()
    stub = (pkg / "_core.pyi").read_text()
    for name in ("class CoreEnv", "class CoreVectorEnv", "def bench_rust_steps", "def builtin_worlds"):
        assert name in stub
    assert aifnav.__version__ == aifnav._core.__version__


def test_make_vec_defaults_to_the_native_vector_env() -> None:
    envs = gym.make_vec("aifnav/Circles-v0", num_envs=2)
    assert isinstance(envs.unwrapped, aifnav.AifnavVectorEnv)
    assert envs.unwrapped.spec is not None and envs.unwrapped.spec.kwargs["vectorization_mode"] == "vector_entry_point"


def test_every_public_name_has_a_docstring() -> None:
    import inspect

    missing = []
    for module in (aifnav, aifnav._core, aifnav.envs):
        for name in getattr(module, "__all__", None) or [n for n in dir(module) if not n.startswith("_")]:
            obj = getattr(module, name)
            if not (inspect.isclass(obj) or callable(obj)):
                continue
            if not (obj.__doc__ or "").strip():
                missing.append(f"{module.__name__}.{name}")
            if inspect.isclass(obj):
                for attr, member in vars(obj).items():
                    if attr.startswith("_") or not (callable(member) or isinstance(member, property) or inspect.isdatadescriptor(member)):
                        continue
                    if not (getattr(member, "__doc__", None) or "").strip():
                        missing.append(f"{module.__name__}.{name}.{attr}")
    assert missing == []


def test_observation_shape_comes_from_the_world_camera(tmp_path: Path) -> None:
    from gymnasium.utils.env_checker import check_env
    from gymnasium.utils.passive_env_checker import env_render_passive_checker

    from conftest import WORLDS

    text = (WORLDS / "circles.toml").read_text().replace("output_px = [80, 80]", "output_px = [64, 48]")
    world = tmp_path / "wide.toml"
    world.write_text(text)
    env = gym.make("aifnav/World-v0", world=world, task="navigation", render_mode="rgb_array", render_scale=2)
    assert env.observation_space["image"].shape == (48, 64, 3)
    obs, _ = env.reset(seed=0)
    assert obs["goal"].shape == (48, 64, 3)
    assert env.render().shape == (96, 256, 3)
    check_env(env.unwrapped, skip_render_check=True)  # the `human` mode needs a display
    env_render_passive_checker(env.unwrapped)
    envs = gym.make_vec("aifnav/World-v0", num_envs=2, world=world)
    assert envs.reset(seed=0)[0].shape == (2, 48, 64, 3)
