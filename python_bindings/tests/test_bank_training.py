"""Bad input of decoder training from Python (`aifnav._core.train_decoder`,
`aifnav._core.assemble_bank`, `aifnav.bank_training.train_bank`): refused
before any training; the Ray-trained bank itself is tested in test_ray.py."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

import aifnav
from aifnav import bank_training

REPO = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"profile": "huge"}, ValueError, "profile = 'huge'"),
        ({"backend": "dask"}, ValueError, "backend = 'dask'"),
        ({"epochs": 0}, ValueError, "epochs = 0 must be an int >= 1"),
        ({"seed": -1}, ValueError, "seed = -1"),
        ({"worlds": ["atlantis"]}, FileNotFoundError, "atlantis"),
        ({"worlds": []}, ValueError, "non-empty list"),
        ({"worlds": "squares"}, ValueError, "non-empty list"),
        ({"worlds": ["squares", "squares"]}, ValueError, "worlds lists squares more than once"),
        ({"worlds": ["squares", "busy_room"]}, ValueError, "poses of different dimensions"),
        ({"worlds": ["squares"], "classifier": True}, ValueError, "classifier=True needs at least 2 worlds"),
        ({"classifier": "yes"}, TypeError, "classifier = 'yes' must be a bool"),
    ],
)
def test_train_bank_refuses_bad_input_before_training(
    tmp_path: Path, kwargs: dict[str, object], error: type[Exception], match: str
) -> None:
    args: dict[str, object] = {"worlds": ["squares", "circles"], "profile": "tiny", "backend": "local", **kwargs}
    worlds = args.pop("worlds")
    with pytest.raises(error, match=match):
        bank_training.train_bank(worlds, tmp_path / "out", **args)  # type: ignore[arg-type]
    assert not (tmp_path / "out").exists()


def test_train_bank_refuses_a_folder_that_holds_a_bank(bank: Path) -> None:
    with pytest.raises(ValueError, match="already holds a model bank"):
        bank_training.train_bank(["squares", "circles"], bank, profile="tiny", backend="local")


def test_the_core_training_functions_refuse_bad_input(bank: Path, tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="huge"):
        aifnav._core.train_decoder("squares", tmp_path / "a", profile="huge")
    with pytest.raises(ValueError, match="epochs = 0 must be >= 1"):
        aifnav._core.train_decoder("squares", tmp_path / "a", profile="tiny", epochs=0)
    with pytest.raises(FileNotFoundError):
        aifnav._core.train_decoder("atlantis.toml", tmp_path / "a", profile="tiny")
    with pytest.raises(ValueError, match="at least 2 worlds"):
        aifnav._core.train_classifier(["squares"], [0], tmp_path / "c", profile="tiny")
    with pytest.raises(ValueError, match=r"classes \[0, 0\] must give each"):
        aifnav._core.train_classifier(["squares", "circles"], [0, 0], tmp_path / "c", profile="tiny")
    with pytest.raises(ValueError, match=r"classes \[0\] must give each"):
        aifnav._core.train_classifier(["squares", "circles"], [0], tmp_path / "c", profile="tiny")
    with pytest.raises(FileNotFoundError):
        aifnav._core.train_classifier(["squares", "atlantis.toml"], [0, 1], tmp_path / "c", profile="tiny")
    with pytest.raises(ValueError, match="at least one decoder"):
        aifnav._core.assemble_bank(tmp_path / "b", [])
    # A classifier whose classes are not the decoders' worlds (here: the decoders of the other order).
    with pytest.raises(ValueError, match="differ from the decoders' worlds"):
        aifnav._core.assemble_bank(tmp_path / "b", [bank / "decoder-squares"], classifier=bank / "classifier")
    with pytest.raises(FileNotFoundError):
        aifnav._core.assemble_bank(tmp_path / "b", [bank / "decoder-squares"], classifier=tmp_path / "no-classifier")
    with pytest.raises(FileNotFoundError):
        aifnav._core.assemble_bank(tmp_path / "b", [tmp_path / "nowhere" / "decoder-squares"])
    stem = bank / "decoder-squares"
    with pytest.raises(ValueError, match="both of class 0"):
        aifnav._core.assemble_bank(tmp_path / "b", [stem, stem])
    with pytest.raises(ValueError, match="no decoder for class 0"):
        aifnav._core.assemble_bank(tmp_path / "b", [bank / "decoder-circles"])
    assert not (tmp_path / "b").exists() and not (tmp_path / "c").exists()


def test_a_world_alone_is_class_0_of_its_new_bank(tmp_path: Path) -> None:
    # circles' file says class 1; alone in a new bank it is class 0, as with `aifnav train`.
    summaries = bank_training.train_bank(["circles"], tmp_path / "out", profile="tiny", backend="local")
    assert [(s["world"], s["class"]) for s in summaries] == [("circles", 0)]
    agent = aifnav.Agent.load(tmp_path / "out")
    assert agent.area == (-8.0, 8.0, -8.0, 8.0)


def test_a_world_seen_from_nowhere_is_refused_before_its_decoder_trains(tmp_path: Path) -> None:
    # The squares wall moved behind the robot (the camera faces +y): every
    # pose sees floor and sky only, the check `aifnav train` runs refuses it.
    text = (REPO / "env" / "worlds" / "squares.toml").read_text()
    behind = re.sub(r"center = \[([-\d.]+), ([\d.]+),", r"center = [\1, -\2,", text)
    assert behind.count(", -17.") == text.count(", 17.") > 0
    world = tmp_path / "behind.toml"
    world.write_text(behind.replace('name = "squares"', 'name = "behind"', 1))
    with pytest.raises(ValueError, match=r"world `behind`: .* \(100%\) show nothing of the world"):
        aifnav._core.train_decoder(str(world), tmp_path / "part", profile="tiny")
    assert not list((tmp_path / "part").glob("decoder-*"))
    with pytest.raises(ValueError, match="show nothing of the world"):
        bank_training.train_bank([str(world)], tmp_path / "out", profile="tiny", backend="local")
    assert not (tmp_path / "out" / "bank.json").exists()
