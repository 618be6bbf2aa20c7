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


@contextlib.contextmanager
def ray_session(address: str | None, workers: int | None) -> Iterator[None]:
    """Ray initialised for the ``with`` block (see the module docs)."""
    import ray

    started = False
    if not ray.is_initialized():
        if address is None:
            ray.init(num_cpus=workers or os.cpu_count() or 1, include_dashboard=False)
        else:
            ray.init(address=address)
        started = True
    try:
        yield
    finally:
        if started:
            ray.shutdown()


def one_cpu_task(fn: Callable[..., Any], retries: int) -> Any:
    """``fn`` as a Ray remote function of one CPU and one rayon thread,
    retried ``retries`` times after a worker's death."""
    import ray

    return ray.remote(
        num_cpus=1,
        max_retries=retries,
        retry_exceptions=False,
        runtime_env={"env_vars": {"RAYON_NUM_THREADS": "1"}},
    )(fn)
