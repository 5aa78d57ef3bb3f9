"""Batch segmentation of a dataset: every frame into its own output folder, resumable, locally or on Dask.

:func:`segment_dataset` segments every frame of a :class:`~scenecut3d.datasets.sequences.Sequence`
(or a dataset folder) into ``OUT/<frame name>/`` (``labels.png``, ``overlay.png``,
``segments.json``, optionally PLYs and ``scene.glb``), written all at once by
:func:`scenecut3d.export.write_outputs` with ``segments.json`` last. A frame whose ``segments.json``
exists is finished and skipped, so an interrupted batch resumes where it stopped. A frame that
fails (unreadable file, bad depth, full disk, a worker process that dies on it) is recorded with
its message and the batch goes on. SIGTERM or SIGINT stops the batch: its worker processes are
ended, the summary of the frames that finished is written, and :class:`Terminated` or
``KeyboardInterrupt`` is raised.

Engines
-------
``local`` (the default)
    In this process, or in a pool of spawned worker processes: by default one per available CPU
    core, but no more than one per 16 frames to segment (a process takes about as long to start as
    ten frames take to segment), so small batches run in this process, where consecutive frames
    overlap on the cores as in :meth:`SceneCut.stream`.
``dask``
    Tasks on a ``dask.distributed`` cluster: a given ``client``, a ``scheduler`` address, or a
    ``LocalCluster`` started for the run. Needs the optional extra: ``pip install 'scenecut3d[dask]'``.

Either way a task carries one :class:`~scenecut3d.datasets.sequences.FrameRef` (file paths and
the camera; of a ROS bag, the bag's path, topics and message times) and returns one small
:class:`FrameResult`: workers read the images (the bag's two messages) and write the outputs
themselves, by path, so the paths must be valid on every worker (a shared filesystem).
Each worker process builds the pipeline, and loads any boundary model, once per configuration.

:func:`segment_frame` is the unit of work: a plain function of picklable arguments, usable by
other executors too.
"""

from __future__ import annotations

import collections
import concurrent.futures
import contextlib
import dataclasses
import functools
import itertools
import multiprocessing
import os
import signal
import sys
import threading
import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path

from ._signals import Terminated  # defined there so that the CLI catches it without importing this module
from ._validate import positive_integer

__all__ = ["FrameResult", "BatchSummary", "Terminated", "segment_frame", "segment_dataset", "default_workers",
           "SUMMARY_FILE", "ENGINES", "DASK_INSTALL"]

SUMMARY_FILE = "batch_summary.json"
ENGINES = ("local", "dask")
DASK_INSTALL = "pip install 'scenecut3d[dask]'"

# One pipeline per process and configuration, built on first use (SceneCut holds no per-frame state);
# the lock makes the threads of one Dask worker share a single build.
_pipelines: dict = {}
_pipelines_lock = threading.Lock()

# Frames per worker process at least, by default: starting one (imports, pipeline) costs about as
# much as segmenting ten frames.
_FRAMES_PER_PROCESS = 16

_WORKER_DIED = "its worker process died while segmenting it (a crash, out of memory or killed)"


@dataclass
class FrameResult:
    """What became of one frame.

    Attributes
    ----------
    id : str
    status : {"done", "skipped", "failed"}
        Segmented now, finished by an earlier run, or failed.
    message : str or None
        Why it failed.
    seconds : float
        Time spent on it (reading, segmenting, writing).
    n_planes, n_objects : int or None
        Segment counts of a frame segmented now.
    """

    id: str
    status: str
    message: str | None = None
    seconds: float = 0.0
    n_planes: int | None = None
    n_objects: int | None = None

    def to_dict(self) -> dict:
        return {k: v for k, v in self.__dict__.items() if v is not None}


@dataclass
class BatchSummary:
    """The outcome of :func:`segment_dataset`.

    Attributes
    ----------
    dataset : str
    output : Path
    results : list of FrameResult
        In the dataset's frame order.
    elapsed : float
        Wall-clock seconds of the whole batch, starting workers included.
    engine : str
        Where the frames ran: ``"local, 4 processes"``, ``"dask tcp://10.0.0.5:8786, 32 workers"``.
    interrupted : {None, "SIGTERM", "SIGINT"}
        The signal that stopped the batch early; ``results`` then holds only the frames that finished.
    pairing : dict or None
        For a ROS bag, how its messages were paired into frames (:attr:`~scenecut3d.datasets.rosbag.BagSequence.pairing`).
    """

    dataset: str
    output: Path
    results: list = field(default_factory=list)
    elapsed: float = 0.0
    engine: str = "local"
    interrupted: str | None = None
    pairing: dict | None = None

    def _with(self, status: str) -> list:
        return [r for r in self.results if r.status == status]

    @property
    def done(self) -> list:
        return self._with("done")

    @property
    def skipped(self) -> list:
        return self._with("skipped")

    @property
    def failed(self) -> list:
        return self._with("failed")

    @property
    def frames_per_second(self) -> float:
        """Frames segmented (not skipped) per wall-clock second."""
        return len(self.done) / self.elapsed if self.elapsed > 0 else 0.0

    @property
    def ok(self) -> bool:
        return not self.failed

    def to_dict(self) -> dict:
        return {"dataset": self.dataset, "output": os.fspath(self.output), "engine": self.engine,
                "frames": len(self.results), "done": len(self.done), "skipped": len(self.skipped),
                "failed": len(self.failed), "elapsed_s": self.elapsed, "frames_per_second": self.frames_per_second,
                "interrupted": self.interrupted, **({} if self.pairing is None else {"pairing": self.pairing}),
                "results": [r.to_dict() for r in self.results]}

    def report(self) -> str:
        """A few lines for people: counts, speed, engine, and every failed frame with its message."""
        lines = [("" if self.interrupted is None else f"interrupted by {self.interrupted}: ")
                 + f"{len(self.results)} frames: {len(self.done)} segmented, {len(self.skipped)} already done, "
                 f"{len(self.failed)} failed in {self.elapsed:.1f} s ({self.frames_per_second:.2f} frames/s; {self.engine})"]
        if self.pairing is not None:
            from .datasets.rosbag import pairing_report

            lines.append(pairing_report(self.pairing))
        lines += [f"failed {r.id}: {r.message}" for r in self.failed]
        return "\n".join(lines)


def default_workers() -> int:
    """The CPU cores this process may run on: the local engine's number of worker processes."""
    if hasattr(os, "sched_getaffinity"):
        return len(os.sched_getaffinity(0))
    return os.cpu_count() or 1


@contextlib.contextmanager
def _signals_raise():
    """In the main thread: SIGTERM raises :class:`Terminated`, SIGINT ``KeyboardInterrupt``, once.

    After the first of them both are ignored until the block ends, so that shutting down is not
    cut short. A signal with a handler of the application's own (not Python's default) keeps it.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    raising = {signal.SIGTERM: (signal.SIG_DFL, Terminated), signal.SIGINT: (signal.default_int_handler, KeyboardInterrupt)}
    previous = {signum: signal.getsignal(signum) for signum in raising}
    ours = [signum for signum, (default, _) in raising.items() if previous[signum] is default]

    def handler(signum, frame):
        for other in ours:
            signal.signal(other, signal.SIG_IGN)
        raise raising[signum][1]()

    for signum in ours:
        signal.signal(signum, handler)
    try:
        yield
    finally:
        for signum in ours:
            signal.signal(signum, previous[signum])


def _pipeline(config):
    from .pipeline import SceneCut

    key = repr(config)
    with _pipelines_lock:
        if key not in _pipelines:
            _pipelines[key] = SceneCut(config)
        return _pipelines[key]


def _check_pipeline(config) -> None:
    """Build (and keep) the pipeline of ``config`` here, raising what its construction raises."""
    _pipeline(config)


def _message(error: Exception) -> str:
    if isinstance(error, (ValueError, TypeError)):
        return str(error)
    if isinstance(error, OSError) and error.strerror:
        # the export's errors name their file in strerror: "cannot write labels.png in OUT/f1: ..."
        return error.strerror if error.filename is None else f"{error.strerror}: {os.fspath(error.filename)}"
    return f"{type(error).__name__}: {error}"


def segment_frame(frame_ref, out, config=None, *, ply: bool = False, glb: bool = False, pcd: bool = False,
                  overwrite: bool = False, strict: bool = False, world_frame: bool = False) -> FrameResult:
    """Segment one frame into ``out/<frame name>/``, never raising for a bad frame.

    Temporary files that a process killed while writing this frame left in its folder are removed
    first; a frame that fails leaves no new file behind.

    Parameters
    ----------
    frame_ref : FrameRef
        From :mod:`scenecut3d.datasets.sequences`; its ``name`` (unique in its dataset) names the
        output folder and the result.
    out : path-like
        The batch's output folder (must exist).
    config : SceneCutConfig, optional
    ply, glb, pcd : bool
        Also write per-segment PLYs / ``scene.glb`` / the labelled ``scene.pcd`` (see
        :func:`scenecut3d.export.write_outputs`).
    overwrite : bool
        Segment even if ``segments.json`` exists.
    strict : bool
        Fail a frame whose depth is implausible (see :meth:`scenecut3d.Frame.from_arrays`) instead
        of warning (:class:`scenecut3d.DepthScaleWarning`).
    world_frame : bool
        Write the geometry in the world frame of the frame's ``pose`` (see
        :func:`scenecut3d.export.write_outputs`); a frame without a pose fails. A frame with a
        pose has it in ``segments.json`` under ``"pose"`` either way.

    Returns
    -------
    FrameResult
        ``failed`` with the message for any ``Exception`` (reading, segmenting or writing).
    """
    from .export import is_finished, remove_temporary_files, write_outputs

    start = time.perf_counter()
    folder = Path(out) / frame_ref.name
    if not overwrite and is_finished(folder):
        return FrameResult(frame_ref.name, "skipped")
    try:
        posed = _pose_options(frame_ref, world_frame)
        remove_temporary_files(folder)
        seg = _pipeline(config)(frame_ref.frame(strict=strict))
        write_outputs(seg, folder, ply=ply, glb=glb, pcd=pcd, **posed)
    except Exception as e:  # noqa: BLE001 - a failing frame must not stop the batch
        return _failed(frame_ref.name, folder, _message(e), start)
    return FrameResult(frame_ref.name, "done", None, time.perf_counter() - start, len(seg.planes), len(seg.objects))


def _pose_options(frame_ref, world_frame: bool) -> dict:
    """:func:`~scenecut3d.export.write_outputs`'s ``pose`` and ``world_frame`` for a frame: its pose
    (with a bag frame's ROS frame ids) when it has one; ``ValueError`` when ``world_frame`` needs one it lacks."""
    from .export import pose_to_dict

    if frame_ref.pose is None:
        if world_frame:
            raise ValueError(f"frame {frame_ref.name} has no camera pose, which world-frame outputs need")
        return {}
    frames = {"world_frame_id": getattr(frame_ref, "world_frame_id", None),
              "camera_frame_id": getattr(frame_ref, "camera_frame_id", None)}
    return {"pose": pose_to_dict(frame_ref.pose, **{k: v for k, v in frames.items() if v}), "world_frame": world_frame}


def _failed(name: str, folder: Path, message: str, start: float) -> FrameResult:
    with contextlib.suppress(OSError):
        folder.rmdir()  # only when empty: what a killed earlier attempt created
    return FrameResult(name, "failed", message, time.perf_counter() - start)


def _import_distributed():
    try:
        import distributed
    except ImportError as e:
        raise ImportError(f"the dask engine needs dask.distributed, which is not installed: {DASK_INSTALL}") from e
    return distributed


def segment_dataset(dataset, out, *, config=None, kind: str | None = None, intrinsics=None, camera: str | None = None,
                    depth_scale: float | None = None, workers: int | None = None, engine: str | None = None,
                    scheduler: str | None = None, client=None, progress: bool | None = None, ply: bool = False,
                    glb: bool = False, pcd: bool = False, overwrite: bool = False, max_frames: int | None = None,
                    on_result=None, strict: bool = False, world_frame: bool = False,
                    **dataset_options) -> BatchSummary:
    """Segment every frame of a dataset into ``out/<frame name>/``, locally or on a Dask cluster.

    Parameters
    ----------
    dataset : Sequence or path-like
        A :class:`~scenecut3d.datasets.sequences.Sequence`, or a folder read by
        :func:`~scenecut3d.datasets.sequences.open_dataset` with ``kind``, ``intrinsics``,
        ``camera`` and ``depth_scale``.
    out : path-like
        Output folder, created if needed; ``batch_summary.json`` is written into it at the end.
    config : SceneCutConfig, optional
        Checked before any frame runs: a configuration whose pipeline cannot be built (a missing
        boundary model file) raises here, in this process (``local``) or on one worker (``dask``).
    workers : int, optional
        ``local``: frames segmented at once, 1 in this process, more in a pool of spawned worker
        processes (never more than the frames to segment); default :func:`default_workers` (one
        per available core), at most one per 16 frames to segment. ``dask`` without ``client`` or
        ``scheduler``: the worker processes of the ``LocalCluster`` started for the run (one
        thread each; default :func:`default_workers`).
    engine : {"local", "dask"}, optional
        Default ``"dask"`` when ``client`` or ``scheduler`` is given, else ``"local"``.
    scheduler : str, optional
        Address of a running Dask scheduler (``"tcp://HOST:8786"``); a client is opened for the run
        and closed after it.
    client : distributed.Client, optional
        A client to submit to (left open).
    progress : bool, optional
        Show a tqdm progress bar (frames/s), advanced as frames complete, on stderr; by default
        only when stderr is a terminal.
    ply, glb, pcd, overwrite, strict, world_frame
        As :func:`segment_frame`; without ``overwrite``, finished frames are skipped (also those
        written without ``world_frame``). ``world_frame`` needs a dataset with poses (TUM
        ``groundtruth.txt``, ``trajectory.log``, a bag's tf or pose topic).
    max_frames : int, optional
        Only the first ``max_frames`` frames.
    on_result : callable, optional
        Called in this process with each :class:`FrameResult` as it completes (skipped frames
        first, then in completion order).
    **dataset_options
        Further arguments of the dataset's reader: a ROS bag's ``color_topic``, ``depth_topic``,
        ``camera_info_topic``, ``pose_topic``, ``max_time_difference``
        (:func:`~scenecut3d.datasets.rosbag.read_bag`).

    Returns
    -------
    BatchSummary

    Raises
    ------
    ValueError
        For a dataset that cannot be read, an output path that is a file, bad options, or a
        ``config`` whose pipeline cannot be built (a missing boundary model file).
    ImportError
        For ``engine="dask"`` without ``dask.distributed`` installed.
    OSError
        When the Dask scheduler cannot be reached, or ``batch_summary.json`` cannot be written
        (the frames' outputs are complete; the previous summary, if any, stays).
    ChildProcessError
        When the processes of the local pool die on start-up.
    Terminated, KeyboardInterrupt
        On SIGTERM / SIGINT (when called from the main thread, and the signal has Python's default
        handling): the local pool's workers are terminated, or the Dask frames in flight cancelled
        and a local cluster closed; once the frames have started, ``batch_summary.json`` of the
        frames whose results arrived is written (``interrupted``: the signal's name) first. A
        second signal meanwhile is ignored.

    Notes
    -----
    Every frame ends with one output folder and one entry in the summary, its files appearing all
    at once: a frame whose worker dies is run again (Dask reschedules its task; the local pool
    restarts and runs the frames that were in flight one at a time, so the frame that kills its
    process fails alone), and a repeated attempt replaces the same files with identical ones.
    """
    from tqdm import tqdm

    from .datasets.rosbag import BAG_OPTIONS
    from .datasets.sequences import Sequence, open_dataset
    from .export import is_finished, remove_temporary_files, write_json

    for name in dataset_options:
        if name not in BAG_OPTIONS:
            raise TypeError(f"segment_dataset() got an unexpected keyword argument {name!r}")
    for name, value in (("workers", workers), ("max_frames", max_frames)):
        if value is not None:
            positive_integer(value, name)
    if engine is None:
        engine = "dask" if client is not None or scheduler is not None else "local"
    if engine not in ENGINES:
        raise ValueError(f"unknown engine {engine!r}: expected one of {', '.join(ENGINES)}")
    if engine == "local" and (client is not None or scheduler is not None):
        raise ValueError("a Dask scheduler or client needs the dask engine")
    if client is not None and scheduler is not None:
        raise ValueError("give a Dask scheduler address or a client, not both")
    if workers is not None and (client is not None or scheduler is not None):
        raise ValueError("workers sizes the local pool or a local Dask cluster, not a given scheduler or client")
    if engine == "dask":
        _import_distributed()
    if isinstance(dataset, Sequence):
        if any(v is not None for v in (kind, intrinsics, camera, depth_scale)) or dataset_options:
            raise ValueError("kind, intrinsics, camera, depth_scale and the reader's options apply to a dataset "
                             "folder or bag, not to a Sequence")
    else:
        dataset = open_dataset(dataset, kind, intrinsics=intrinsics, camera=camera, depth_scale=depth_scale,
                               **dataset_options)
    frames = list(dataset.frames[:max_frames])
    if not frames:
        raise ValueError(f"dataset {os.fspath(dataset.root)!r} has no frames")
    if world_frame and all(f.pose is None for f in frames):
        raise ValueError(f"dataset {os.fspath(dataset.root)!r} has no camera poses, which world-frame outputs need "
                         "(a TUM groundtruth.txt, a trajectory.log, a bag's /tf or --pose-topic)")
    ids = [f.name for f in frames]
    if len(set(ids)) != len(ids):
        raise ValueError(f"dataset {os.fspath(dataset.root)!r} has duplicate frame names")
    out = Path(out).absolute()  # workers may run in another directory
    if out.exists() and not out.is_dir():
        raise ValueError(f"output folder {os.fspath(out)!r} is occupied by a file")
    if progress is None:
        progress = sys.stderr.isatty()

    results, interrupted, description, started = {}, None, engine, False
    start = time.perf_counter()
    with _signals_raise():  # until the summary is written
        try:
            with contextlib.ExitStack() as stack:
                if engine == "dask":
                    client = _dask_client(stack, workers, scheduler, client)
                    client.submit(_check_pipeline, config, key=f"scenecut3d-config-{uuid.uuid4().hex}").result()
                else:
                    _check_pipeline(config)
                out.mkdir(parents=True, exist_ok=True)
                remove_temporary_files(out)  # a summary being written when an earlier run was killed
                todo = [ref for ref in frames if overwrite or not is_finished(out / ref.name)]
                names_todo = {ref.name for ref in todo}
                skipped = [FrameResult(name, "skipped") for name in ids if name not in names_todo]
                # The frames still to do are segmented even if a file appears meanwhile: a repeated attempt
                # (after a worker died) then counts as done, not skipped.
                task = functools.partial(segment_frame, out=out, config=config, ply=ply, glb=glb, pcd=pcd, overwrite=True,
                                         strict=strict, world_frame=world_frame)
                with tqdm(total=len(frames), initial=len(skipped), unit="frame", desc="segmenting",
                          disable=not progress, file=sys.stderr, dynamic_ncols=True) as bar:
                    def record(result):
                        results[result.id] = result
                        bar.update()
                        if on_result is not None:
                            on_result(result)

                    for result in skipped:
                        results[result.id] = result
                        if on_result is not None:
                            on_result(result)
                    started = True
                    if engine == "local":
                        n = _local_processes(len(todo), workers)
                        description = "local" if not todo else f"local, {n} process{'es' if n > 1 else ''}"
                        _run_local(todo, task, config, n, record)
                    else:
                        n = len(client.scheduler_info()["workers"])
                        description = f"dask {client.scheduler.address}, {n} workers"
                        _run_dask(todo, task, client, record)
        except (Terminated, KeyboardInterrupt) as e:
            if not started:  # stopped before the frames: no summary
                raise
            interrupted = e
        signal_name = None if interrupted is None else "SIGTERM" if isinstance(interrupted, Terminated) else "SIGINT"
        summary = BatchSummary(os.fspath(dataset.root), out, [results[i] for i in ids if i in results],
                               time.perf_counter() - start, description, signal_name, getattr(dataset, "pairing", None))
        try:
            write_json(out / SUMMARY_FILE, summary.to_dict())
        except OSError as e:
            message = f"{summary.report().splitlines()[0]}, but {e.strerror or e}"
            raise (OSError(e.errno, message) if e.errno else OSError(message)) from e
        if interrupted is not None:
            raise interrupted
    return summary


def _local_processes(n_todo: int, workers: int | None) -> int:
    """The local engine's processes for ``n_todo`` frames: ``workers``, else one per core and at most one per 16 frames."""
    if workers:
        return min(workers, n_todo)
    return min(default_workers(), -(-n_todo // _FRAMES_PER_PROCESS))


def _run_local(todo: list, task, config, n: int, record) -> None:
    """Run ``task`` over ``todo`` here (``n`` 1, consecutive frames overlapping) or in a pool of ``n`` processes."""
    if n == 1:
        _run_stream(todo, task, record)
    elif todo:
        _run_pool(todo, task, config, n, record)


def _run_stream(todo: list, task, record) -> None:
    """What ``task`` does to every frame of ``todo``, in this process, frames overlapping as in
    :meth:`SceneCut.stream`: read here, segmented on the stream's threads, written here. A frame
    that fails to read, segment or write is failed alone."""
    from ._stream import check_stream_arguments, segment_stream
    from .export import remove_temporary_files, write_outputs

    options = task.keywords
    out, cut = Path(options["out"]), _pipeline(options["config"])
    posed = {}  # frame name -> write_outputs' pose options

    def frames():
        for ref in todo:
            start = time.perf_counter()
            try:
                posed[ref.name] = _pose_options(ref, options["world_frame"])
                remove_temporary_files(out / ref.name)
                frame = ref.frame(strict=options["strict"])
            except Exception as e:  # noqa: BLE001 - a failing frame must not stop the batch
                record(_failed(ref.name, out / ref.name, _message(e), start))
                continue
            yield ref, start, frame

    def segment(item):
        ref, start, frame = item
        try:
            return ref, start, cut(frame), None
        except Exception as e:  # noqa: BLE001
            return ref, start, None, e

    for ref, start, seg, error in segment_stream(segment, frames(), *check_stream_arguments(None, None)):
        if error is None:
            try:
                write_outputs(seg, out / ref.name, ply=options["ply"], glb=options["glb"], pcd=options["pcd"],
                              **posed.pop(ref.name))
            except Exception as e:  # noqa: BLE001
                error = e
        if error is None:
            record(FrameResult(ref.name, "done", None, time.perf_counter() - start, len(seg.planes), len(seg.objects)))
        else:
            record(_failed(ref.name, out / ref.name, _message(error), start))


def _run_pool(todo: list, task, config, n: int, record) -> None:
    """Run ``task`` over ``todo`` in ``n`` spawned processes, at most ``2 n`` frames in flight.

    Each pool first builds the pipeline of ``config`` in one worker: a ``ChildProcessError`` if
    the workers cannot start at all.

    A worker process that dies breaks the pool and every frame in flight with it. The pool is
    restarted and those frames run again one at a time: one that kills its process alone is failed,
    the others are done. When anything raises here (SIGTERM's :class:`Terminated`, a
    ``KeyboardInterrupt``), the workers are terminated at once and the pool is shut down before
    it propagates.
    """
    # spawn: native libraries (OpenMP, Open3D) are not fork-safe once loaded
    context = multiprocessing.get_context("spawn")
    queue, suspects = collections.deque(todo), collections.deque()
    while queue or suspects:
        pending, broken = {}, False
        pool = concurrent.futures.ProcessPoolExecutor(n, mp_context=context, initializer=_ignore_sigint)
        try:
            try:
                pool.submit(_check_pipeline, config).result()
            except concurrent.futures.process.BrokenProcessPool as e:
                raise ChildProcessError("the worker processes of the local pool die on start-up (their error is "
                                        "printed above); workers=1 runs the frames in this process") from e
            while pending or (not broken and (queue or suspects)):
                if not broken and suspects and not pending:
                    ref = suspects.popleft()
                    pending[pool.submit(task, ref)] = (ref, True)
                while not broken and not suspects and queue and len(pending) < 2 * n:
                    ref = queue.popleft()
                    pending[pool.submit(task, ref)] = (ref, False)
                done, _ = concurrent.futures.wait(pending, return_when=concurrent.futures.FIRST_COMPLETED)
                for future in done:
                    ref, alone = pending.pop(future)
                    try:
                        record(future.result())
                    except concurrent.futures.process.BrokenProcessPool:
                        broken = True
                        if alone:
                            record(FrameResult(ref.name, "failed", _WORKER_DIED))
                        else:
                            suspects.append(ref)
        except BaseException:
            # A frame cut short leaves only temporary files, which its next attempt removes. Python
            # < 3.14 has no ProcessPoolExecutor.terminate_workers().
            for process in list(pool._processes.values()):
                process.terminate()
            pool.shutdown(wait=True, cancel_futures=True)
            raise
        pool.shutdown(wait=True)


def _ignore_sigint() -> None:
    """Pool worker initializer: Ctrl-C, sent to the whole process group, is for the batch's process to handle."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _absolute(ref):
    """``ref`` with absolute image paths, valid on workers that run in another directory."""
    if Path(ref.color).is_absolute() and Path(ref.depth).is_absolute():
        return ref
    return dataclasses.replace(ref, color=Path(ref.color).absolute(), depth=Path(ref.depth).absolute())


def _dask_client(stack: contextlib.ExitStack, workers: int | None, scheduler, client):
    """``client``, else a client of ``scheduler``, else of a LocalCluster of ``workers`` processes; closed with ``stack``."""
    distributed = _import_distributed()
    if client is not None:
        return client
    if scheduler is None:
        cluster = stack.enter_context(distributed.LocalCluster(
            n_workers=workers or default_workers(), threads_per_worker=1, processes=True, dashboard_address=None))
        return stack.enter_context(distributed.Client(cluster, set_as_default=False))
    try:
        return stack.enter_context(distributed.Client(scheduler, set_as_default=False))
    except OSError as e:
        raise OSError(f"cannot connect to the Dask scheduler at {scheduler}: {e}") from e


def _run_dask(todo: list, task, client, record) -> None:
    """Run ``task`` over ``todo`` as Dask tasks, a bounded number in flight."""
    distributed = _import_distributed()
    if not todo:
        return
    token = uuid.uuid4().hex[:12]
    # Enough tasks in flight to keep every worker busy, few enough for millions of frames.
    window = max(64, 4 * sum(client.nthreads().values()))
    queue = (_absolute(ref) for ref in todo)
    in_flight = {}

    def submit(ref):
        future = client.submit(task, ref, key=f"scenecut3d-frame-{token}-{ref.name}")
        in_flight[future.key] = (ref.name, future)
        return future

    completed = distributed.as_completed([submit(ref) for ref in itertools.islice(queue, window)], loop=client.loop)
    try:
        for future in completed:
            name, _ = in_flight.pop(future.key)
            try:
                result = future.result()
            except distributed.KilledWorker as e:
                result = FrameResult(name, "failed", f"{_WORKER_DIED}, on every attempt: {e}")
            except Exception as e:  # noqa: BLE001 - the task could not run at all; the batch goes on
                result = FrameResult(name, "failed", _message(e))
            future.release()
            record(result)
            for ref in itertools.islice(queue, 1):
                completed.add(submit(ref))
    except BaseException:
        client.cancel([f for _, f in in_flight.values()])
        raise
