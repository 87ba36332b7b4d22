"""The Dask side of :func:`studies.runner.keep_workers`: a worker plugin that runs the study's
``warm`` function once in each worker process, also in workers that join the cluster later.

Imported only when a run goes to a Dask scheduler (``dask.distributed`` is the optional
``cluster`` extra).
"""

from __future__ import annotations

import asyncio

from distributed.diagnostics.plugin import WorkerPlugin

#: one plugin of this name per cluster: registering it again replaces it
NAME = "visinav-warm"


class WarmWorker(WorkerPlugin):
    """Run ``warm()`` when a worker starts (or when the plugin is registered with running workers)."""

    name = NAME

    def __init__(self, warm):
        self.warm = warm

    async def setup(self, worker):
        # on a thread: the worker's event loop keeps answering the scheduler's heartbeats while
        # the imports and kernels load (seconds)
        await asyncio.get_running_loop().run_in_executor(None, self.warm)


def register_warm(client, warm) -> None:
    """Register ``warm`` (a picklable module-level function, or None for nothing) on ``client``'s cluster."""
    if warm is not None:
        client.register_plugin(WarmWorker(warm), name=NAME)
