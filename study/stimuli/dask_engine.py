"""The render engine on a Dask cluster (``dask.distributed``): ``b2f study build --scheduler ADDR``.

The client connects to an existing scheduler, checks that every worker runs the client's toolkit
version, registers :class:`RenderWorkerPlugin` (each worker, and every worker that joins later,
initialises headless GL once through ``render.stimulus.init_worker``), scatters the render
settings' files once (:mod:`study.stimuli.render_assets`) and submits one task per video, keyed by
its render input key. A worker that dies is replaced by its nanny and the scheduler re-runs its
tasks elsewhere (``distributed.scheduler.allowed-failures`` deaths per task); a task that raises
is retried ``RETRIES`` times. A scheduler that cannot be reached, or goes away, is one
``ConnectionError`` naming it; the videos received until then are in the package and the caches.
"""

from __future__ import annotations

import asyncio
import logging
from collections.abc import Iterator, Mapping
from concurrent.futures import CancelledError
from typing import Any

import requests
from distributed import Client, Future, WorkerPlugin, as_completed

from study.stimuli.render_assets import AssetBundle
from study.stimuli.render_worker import WORKER_VERSION, RenderedVideo, RenderJob, render_job

logger = logging.getLogger(__name__)

#: times a task that raised is re-run before the build fails
RETRIES = 2
#: seconds to wait for the scheduler to answer
CONNECT_TIMEOUT_S = 10.0
#: seconds to wait for the dashboard to answer before its link is printed
DASHBOARD_TIMEOUT_S = 2.0


class RenderWorkerPlugin(WorkerPlugin):
    """Makes a Dask worker a render worker: headless GL chosen and the model cache started, with
    llvmpipe rasterising in the rendering thread when the render slots (worker threads) on the
    worker's host fill its CPUs (``render.stimulus.gl_threads_for``, as the local pool does)."""

    name = "b2f-render"

    async def setup(self, worker: Any) -> None:
        from render.stimulus import gl_threads_for, init_worker

        init_worker(gl_threads_for(await slots_on_host(worker)))


async def slots_on_host(worker: Any) -> int:
    """Worker threads of every worker the scheduler knows on ``worker``'s host (this worker's own
    when the scheduler cannot say)."""
    own = int(getattr(worker.state, "nthreads", 1) or 1)
    try:
        ident = await worker.scheduler.identity()
    except (OSError, TimeoutError):
        return own
    slots = sum(int(w.get("nthreads", 1)) for w in ident.get("workers", {}).values() if w.get("host") == worker.ip)
    return max(own, slots)


class _QuietReconnect(logging.Filter):
    """Drops ``distributed.client``'s tracebacks of a lost scheduler connection: the build reports
    it in one line (:meth:`DaskEngine.result`)."""

    def filter(self, record: logging.LogRecord) -> bool:
        exc = record.exc_info[1] if record.exc_info else None
        return not isinstance(exc, (CancelledError, asyncio.CancelledError, OSError, TimeoutError))


def _worker_version() -> str:
    return WORKER_VERSION


def check_versions(address: str, versions: Mapping[str, str]) -> None:
    """Raise ``ValueError`` naming the workers whose version (worker address -> ``WORKER_VERSION``
    as the worker reports it) is not this client's."""
    other = {w: v for w, v in versions.items() if v != WORKER_VERSION}
    if other:
        raise ValueError(f"Dask scheduler {address}: workers {', '.join(sorted(other))} run "
                         f"{', '.join(sorted(set(other.values())))}, this client {WORKER_VERSION}: "
                         "install the client's version on every worker")


def connect(address: str, timeout_s: float | None = None) -> Client:
    """A client of the scheduler at ``address`` whose workers all run this toolkit version.

    Raises ``ConnectionError`` naming ``address`` when it does not answer within ``timeout_s``
    (default :data:`CONNECT_TIMEOUT_S`), ``ValueError`` for workers of another version."""
    timeout = CONNECT_TIMEOUT_S if timeout_s is None else timeout_s
    try:
        client = Client(address, timeout=timeout, set_as_default=False)
    except (OSError, TimeoutError) as exc:
        raise ConnectionError(f"Dask scheduler {address}: cannot connect ({exc})") from None
    try:
        try:
            versions = client.run(_worker_version)
        except ImportError as exc:
            raise ValueError(f"Dask scheduler {address}: a worker cannot import the toolkit ({exc}): "
                             f"install {WORKER_VERSION} on every worker") from None
        check_versions(address, versions)
        threads = {w: info.get("nthreads", 1) for w, info in client.scheduler_info()["workers"].items()}
        several = sorted(w for w, n in threads.items() if n > 1)
        if several:
            logger.warning("Dask workers %s have several threads: each renders one video at a time "
                           "(start them with --nthreads 1 --nworkers N)", ", ".join(several))
        client.register_plugin(RenderWorkerPlugin())
    except BaseException:
        client.close()
        raise
    return client


def dashboard_link(client: Client) -> str | None:
    """The scheduler's dashboard link when the dashboard answers from here, else ``None``."""
    link = client.dashboard_link
    try:
        ok = requests.get(link, timeout=DASHBOARD_TIMEOUT_S).status_code < 400
    except requests.RequestException:
        ok = False
    return link if ok else None


class DaskEngine:
    """Render jobs as tasks of the cluster at ``address`` (``assets``: files the jobs need)."""

    def __init__(self, address: str, assets: AssetBundle | None = None,
                 connect_timeout_s: float | None = None) -> None:
        self.address = address
        self.assets = assets
        self.connect_timeout_s = connect_timeout_s
        self.client: Client | None = None
        self._assets_future: Future | None = None
        self.dashboard: str | None = None
        self._quiet = _QuietReconnect()
        self._results: dict[str, Any] = {}

    def __enter__(self) -> DaskEngine:
        self.client = connect(self.address, self.connect_timeout_s)
        logging.getLogger("distributed.client").addFilter(self._quiet)
        self.dashboard = dashboard_link(self.client)
        if self.dashboard is not None:
            logger.info("Dask dashboard: %s", self.dashboard)
        if self.assets is not None:
            self._assets_future = self.client.scatter(self.assets, hash=True, broadcast=False)
        logger.info("Dask scheduler %s: %d workers", self.address, self.workers())
        return self

    def __exit__(self, *exc: object) -> None:
        if self.client is not None:
            self.client.close()
            self.client = None
        logging.getLogger("distributed.client").removeFilter(self._quiet)

    def submit(self, job: RenderJob) -> Future:
        assert self.client is not None
        return self.client.submit(render_job, job, self._assets_future, key=f"b2f-render-{job.key}",
                                  retries=RETRIES)

    def completed(self, futures: list[Future]) -> Iterator[Future]:
        """``futures`` as they finish, their results gathered in the client's background loop
        (so receiving one video overlaps the renders, not the client's writing)."""
        assert self.client is not None  # its own loop: the process's default client may be another
        for future, value in as_completed(futures, with_results=True, raise_errors=False,
                                          loop=self.client.loop):
            self._results[future.key] = value
            yield future

    def result(self, future: Future) -> RenderedVideo:
        """The video of a finished ``future``; a job's own error is raised as it is, a lost
        scheduler as one ``ConnectionError`` naming it."""
        try:
            value = self._results.pop(future.key) if future.key in self._results else future.result()
        except (CancelledError, OSError, TimeoutError) as exc:
            value = exc
        if isinstance(value, CancelledError) or (isinstance(value, (OSError, TimeoutError))
                                                 and self.client is not None and self.client.status != "running"):
            reason = str(value).splitlines()[0] if str(value) else type(value).__name__
            raise ConnectionError(f"Dask scheduler {self.address}: lost during the build ({reason}); "
                                  "the videos received so far are cached, run the build again to "
                                  "render the rest") from None
        if isinstance(value, BaseException):
            raise value
        return value

    def workers(self) -> int:
        if self.client is None:
            return 0
        try:
            return len(self.client.scheduler_info().get("workers", {}))
        except (OSError, TimeoutError):
            return 0
