"""The Ray session and task shape shared by :mod:`aifnav.sweep` and
:mod:`aifnav.bank_training`: a local instance (``num_cpus`` = the workers,
no dashboard) unless an ``address`` joins a running cluster, shut down on
exit only when this process started it; and a task of one CPU with one
rayon thread (the results do not depend on the thread count:
``docs/determinism.md``), retried ``retries`` times when its worker dies
(not when it raises)."""

from __future__ import annotations

import contextlib
import os
from collections.abc import Callable, Iterator
from typing import Any

#: The variable that sets the agent's kernel threads in a worker.
THREADS_VARIABLE = "RAYON_NUM_THREADS"


@contextlib.contextmanager
def ray_session(address: str | None, workers: int | None) -> Iterator[bool]:
    """Ray initialised for the ``with`` block (see the module docs). Yields
    whether every worker of the session already runs one rayon thread: true
    for a local instance this call starts, whose raylet (and so every worker
    it spawns, the ones it starts ahead of time included) inherits
    ``RAYON_NUM_THREADS=1`` from this process during ``ray.init``; false
    when joining a cluster or a running instance, whose tasks then set it
    through their runtime environment (which starts workers of their own)."""
    import ray

    started, one_thread = False, False
    if not ray.is_initialized():
        if address is None:
            before = os.environ.get(THREADS_VARIABLE)
            os.environ[THREADS_VARIABLE] = "1"
            try:
                ray.init(num_cpus=workers or os.cpu_count() or 1, include_dashboard=False)
            finally:
                if before is None:
                    del os.environ[THREADS_VARIABLE]
                else:
                    os.environ[THREADS_VARIABLE] = before
            one_thread = True
        else:
            ray.init(address=address)
        started = True
    try:
        yield one_thread
    finally:
        if started:
            ray.shutdown()


def one_cpu_task(fn: Callable[..., Any], retries: int, workers_have_one_thread: bool = False) -> Any:
    """``fn`` as a Ray remote function of one CPU and one rayon thread,
    retried ``retries`` times after a worker's death. With
    ``workers_have_one_thread`` (what :func:`ray_session` yields) the thread
    count comes from the workers' environment, else from the task's runtime
    environment."""
    import ray

    options: dict[str, Any] = {"num_cpus": 1, "max_retries": retries, "retry_exceptions": False}
    if not workers_have_one_thread:
        options["runtime_env"] = {"env_vars": {THREADS_VARIABLE: "1"}}
    return ray.remote(**options)(fn)
