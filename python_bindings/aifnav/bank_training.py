"""A model bank trained one world per Ray task: each task trains one world's
decoder (:func:`aifnav._core.train_decoder`, the loop of ``aifnav train``,
the GIL released) into its own folder, and the driver assembles the
decoders into one bank (:func:`aifnav._core.assemble_bank`)::

    from aifnav.bank_training import train_bank
    train_bank(["squares", "circles"], "models/", profile="quick")            # a local Ray instance
    train_bank(["squares", "circles"], "models/", address="auto")             # the running cluster
    train_bank(["squares", "circles"], "models/", backend="local")            # this process, one after another
    train_bank(["squares", "circles"], "models/", classifier=True)            # and the context classifier

With ``classifier=True`` one more task, beside the decoders' ones, trains
the context classifier on every world's frames (the same frames the
decoders train on; :func:`aifnav._core.train_classifier`, the loop of
``aifnav train --classifier yes``); without it the agent keeps the context
it is given (``initial_context``) unless calibrations let it weigh the
decoders' evidence. Each task uses one
CPU and one rayon thread; training is bit-identical at a fixed thread
count, and differs within float rounding between thread counts
(docs/determinism.md), so a Ray-trained bank equals one trained with
``RAYON_NUM_THREADS=1``, bit for bit.

Every world is checked (it loads, classes are distinct and fill
``0..N-1``, one pose dimension) before any task starts, and each task
checks its world's sampled views before training, as ``aifnav train`` does:
a world most of whose views show nothing of it is refused (``ValueError``),
one with a few such views trains with a ``UserWarning``. On a cluster,
``out`` must be on a filesystem every node shares (the tasks write there).
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Union

from aifnav import _core
from aifnav.envs import AifnavEnv

__all__ = ["PROFILES", "train_bank"]

#: The training profiles (``aifnav train --profile``).
PROFILES = ("thesis", "quick", "accurate", "tiny")
PathArg = Union[str, "os.PathLike[str]"]


def _train_one(world: str, part: str, profile: str, seed: int, class_index: int, epochs: int | None) -> dict[str, Any]:
    """One world's decoder into ``part`` (what a task runs)."""
    return _core.train_decoder(world, part, profile=profile, seed=seed, class_index=class_index, epochs=epochs)


def _train_classifier(worlds: list[str], classes: list[int], part: str, profile: str, seed: int) -> dict[str, Any]:
    """The context classifier of ``worlds`` into ``part`` (what its task runs)."""
    return _core.train_classifier(worlds, classes, part, profile=profile, seed=seed)


def _plan(worlds: Sequence[str]) -> list[int]:
    """The class of each world (its file's ``class_index`` when every world
    declares a distinct one, else the order given, as ``aifnav train``), after
    checking that each loads and all share one pose dimension."""
    if isinstance(worlds, (str, bytes)) or not isinstance(worlds, Sequence) or not worlds:
        raise ValueError(f"worlds must be a non-empty list of world names or files, got {worlds!r}")
    declared, dims, names = [], set(), []
    for w in worlds:
        if not isinstance(w, (str, os.PathLike)):
            raise TypeError(f"worlds must be names or paths, got {type(w).__name__} {w!r}")
        env = AifnavEnv(world=os.fspath(w))
        declared.append(env._core.world_class)
        names.append(env._core.world_name)
        # A delta action (the default here) has a heading component exactly
        # where poses have one (the rooms): its length is the pose dimension.
        dims.add(env._core.action_dim)
        env.close()
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise ValueError(f"worlds lists {', '.join(dup)} more than once")
    if len(dims) > 1:
        raise ValueError("the worlds have poses of different dimensions; a bank holds one (train them into two banks)")
    if all(c is not None for c in declared) and len(set(declared)) == len(declared):
        # A new bank numbers the declared classes densely from 0 in their
        # order, as `aifnav train` does: a world of class_index 2 trained
        # alone is class 0 of its bank.
        order = sorted(int(c) for c in declared)
        return [order.index(int(c)) for c in declared]
    return list(range(len(worlds)))


def train_bank(
    worlds: Sequence[PathArg],
    out: PathArg,
    *,
    profile: str = "accurate",
    seed: int = 0,
    epochs: int | None = None,
    backend: str = "ray",
    address: str | None = None,
    workers: int | None = None,
    retries: int = 3,
    classifier: bool = False,
) -> list[dict[str, Any]]:
    """Trains one decoder per world (``profile``, ``seed``; ``epochs``
    overrides the profile's decoder epochs) and, with ``classifier``, the
    context classifier of all of them, one Ray task each
    (``backend="ray"``: the Ray instance already initialised here, else the
    cluster at ``address``, else a new local one of ``workers`` CPUs) or one
    after another in this process (``backend="local"``), and writes the bank
    into ``out`` (the training logs stay in ``out/parts/<class>/`` and
    ``out/parts/classifier/``). A task whose worker dies is retried
    (``retries``). Returns the decoders' training summaries in class order,
    then the classifier's (its ``worlds`` and ``val_accuracy``).

    Raises ``ValueError`` / ``TypeError`` / ``FileNotFoundError`` before any
    task for an unknown profile or world, repeated worlds, classes that do
    not fill ``0..N-1``, mixed pose dimensions or a classifier of one world,
    and ``ValueError`` when ``out`` already holds a bank.
    """
    if profile not in PROFILES:
        raise ValueError(f"profile = {profile!r}: expected one of {', '.join(PROFILES)}")
    if backend not in ("ray", "local"):
        raise ValueError(f"backend = {backend!r}: expected 'ray' or 'local'")
    if epochs is not None and (isinstance(epochs, bool) or not isinstance(epochs, int) or epochs < 1):
        raise ValueError(f"epochs = {epochs!r} must be an int >= 1")
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 1 << 64:
        raise ValueError(f"seed = {seed!r} must be an int within 0..2^64")
    if not isinstance(classifier, bool):
        raise TypeError(f"classifier = {classifier!r} must be a bool")
    classes = _plan(worlds)
    if classifier and len(classes) < 2:
        raise ValueError("classifier=True needs at least 2 worlds (a classifier tells worlds apart)")
    out = Path(out)
    if (out / "bank.json").exists():
        raise ValueError(f"{out} already holds a model bank; use another folder")
    parts = out / "parts"
    jobs: list[tuple[Any, ...]] = [
        (_train_one, (os.fspath(w), str(parts / f"{c}"), profile, seed, c, epochs)) for w, c in zip(worlds, classes)
    ]
    if classifier:
        names = [os.fspath(w) for w in worlds]
        jobs.append((_train_classifier, (names, classes, str(parts / "classifier"), profile, seed)))
    if backend == "local":
        summaries = [fn(*args) for fn, args in jobs]
    else:
        summaries = _train_on_ray(jobs, address, workers, retries)
    decoders = sorted(summaries[: len(classes)], key=lambda s: s["class"])
    classifier_stem = str(parts / "classifier" / summaries[-1]["stem"]) if classifier else None
    _core.assemble_bank(
        str(out), [str(parts / str(s["class"]) / s["stem"]) for s in decoders], classifier=classifier_stem
    )
    return decoders + summaries[len(classes) :]


def _train_on_ray(
    jobs: list[tuple[Any, ...]], address: str | None, workers: int | None, retries: int
) -> list[dict[str, Any]]:
    import ray

    from aifnav.ray_session import one_cpu_task, ray_session

    with ray_session(address, workers) as one_thread:
        tasks = {fn: one_cpu_task(fn, retries, one_thread) for fn in {fn for fn, _ in jobs}}
        summaries = list(ray.get([tasks[fn].remote(*args) for fn, args in jobs]))
    # A worker's UserWarning stays in its log: the driver repeats it.
    for s in summaries:
        if s.get("views_warning"):
            warnings.warn(s["views_warning"], UserWarning, stacklevel=3)
    return summaries

