"""Batch segmentation of a dataset: every frame into its own output folder, resumable.

:func:`segment_dataset` segments every frame of a :class:`~scenecut3d.datasets.sequences.Sequence`
(or a dataset folder) into ``OUT/<frame name>/`` (``labels.png``, ``overlay.png``,
``segments.json``, optionally PLYs and ``scene.glb``), written all at once by
:func:`scenecut3d.export.write_outputs` with ``segments.json`` last. A frame whose ``segments.json``
exists is finished and skipped, so an interrupted batch resumes where it stopped. A frame that
fails (unreadable file, bad depth, ...) is recorded with its message and the batch goes on.

:func:`segment_frame` is the per-frame unit of work: a plain function of picklable arguments,
run in-process or in a process pool (``workers``), and reusable by other executors.
"""

from __future__ import annotations

import concurrent.futures
import multiprocessing
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

__all__ = ["FrameResult", "BatchSummary", "segment_frame", "segment_dataset", "SUMMARY_FILE"]

SUMMARY_FILE = "batch_summary.json"

# One pipeline per process, built on first use (SceneCut holds no per-frame state).
_pipelines: dict = {}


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
        Wall-clock seconds of the whole batch.
    """

    dataset: str
    output: Path
    results: list = field(default_factory=list)
    elapsed: float = 0.0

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
        return {"dataset": self.dataset, "output": os.fspath(self.output), "frames": len(self.results),
                "done": len(self.done), "skipped": len(self.skipped), "failed": len(self.failed),
                "elapsed_s": self.elapsed, "frames_per_second": self.frames_per_second,
                "results": [r.to_dict() for r in self.results]}

    def report(self) -> str:
        """A few lines for people: counts, speed, and every failed frame with its message."""
        lines = [f"{len(self.results)} frames: {len(self.done)} segmented, {len(self.skipped)} already done, "
                 f"{len(self.failed)} failed in {self.elapsed:.1f} s ({self.frames_per_second:.2f} frames/s)"]
        lines += [f"failed {r.id}: {r.message}" for r in self.failed]
        return "\n".join(lines)


def _pipeline(config):
    from .pipeline import SceneCut

    key = repr(config)
    if key not in _pipelines:
        _pipelines[key] = SceneCut(config)
    return _pipelines[key]


def segment_frame(frame_ref, out, config=None, *, ply: bool = False, glb: bool = False,
                  overwrite: bool = False) -> FrameResult:
    """Segment one frame into ``out/<frame name>/``, never raising for a bad frame.

    Parameters
    ----------
    frame_ref : FrameRef
        From :mod:`scenecut3d.datasets.sequences`; its ``name`` (unique in its dataset) names the
        output folder and the result.
    out : path-like
        The batch's output folder (must exist).
    config : SceneCutConfig, optional
    ply, glb : bool
        Also write per-segment PLYs / ``scene.glb`` (see :func:`scenecut3d.export.write_outputs`).
    overwrite : bool
        Segment even if ``segments.json`` exists.

    Returns
    -------
    FrameResult
        ``failed`` with the message for any ``Exception`` (reading, segmenting or writing).
    """
    from .export import write_outputs

    start = time.perf_counter()
    folder = Path(out) / frame_ref.name
    if not overwrite and (folder / "segments.json").is_file():
        return FrameResult(frame_ref.name, "skipped")
    try:
        seg = _pipeline(config)(frame_ref.frame())
        write_outputs(seg, folder, ply=ply, glb=glb)
    except (ValueError, TypeError) as e:
        return FrameResult(frame_ref.name, "failed", str(e), time.perf_counter() - start)
    except Exception as e:  # noqa: BLE001 - a failing frame must not stop the batch
        return FrameResult(frame_ref.name, "failed", f"{type(e).__name__}: {e}", time.perf_counter() - start)
    return FrameResult(frame_ref.name, "done", None, time.perf_counter() - start, len(seg.planes), len(seg.objects))


def segment_dataset(dataset, out, *, config=None, kind: str | None = None, intrinsics=None, camera: str | None = None,
                    depth_scale: float | None = None, workers: int = 1, progress: bool | None = None,
                    ply: bool = False, glb: bool = False, overwrite: bool = False, max_frames: int | None = None,
                    on_result=None) -> BatchSummary:
    """Segment every frame of a dataset into ``out/<frame name>/``.

    Parameters
    ----------
    dataset : Sequence or path-like
        A :class:`~scenecut3d.datasets.sequences.Sequence`, or a folder read by
        :func:`~scenecut3d.datasets.sequences.open_dataset` with ``kind``, ``intrinsics``,
        ``camera`` and ``depth_scale``.
    out : path-like
        Output folder, created if needed; ``batch_summary.json`` is written into it at the end.
    config : SceneCutConfig, optional
    workers : int
        Frames segmented at once: 1 runs in this process, more in a pool of worker processes.
    progress : bool, optional
        Show a tqdm progress bar (frames/s) on stderr; by default only when stderr is a terminal.
    ply, glb, overwrite
        As :func:`segment_frame`; without ``overwrite``, finished frames are skipped.
    max_frames : int, optional
        Only the first ``max_frames`` frames.
    on_result : callable, optional
        Called with each :class:`FrameResult` as it completes (in completion order).

    Returns
    -------
    BatchSummary

    Raises
    ------
    ValueError
        For a dataset that cannot be read, an output path that is a file, or bad options.
    """
    from tqdm import tqdm

    from .datasets.sequences import Sequence, open_dataset
    from .export import write_json

    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers must be a positive integer, got {workers!r}")
    if max_frames is not None and (isinstance(max_frames, bool) or not isinstance(max_frames, int) or max_frames < 1):
        raise ValueError(f"max_frames must be a positive integer, got {max_frames!r}")
    if isinstance(dataset, Sequence):
        if any(v is not None for v in (kind, intrinsics, camera, depth_scale)):
            raise ValueError("kind, intrinsics, camera and depth_scale apply to a dataset folder, not to a Sequence")
    else:
        dataset = open_dataset(dataset, kind, intrinsics=intrinsics, camera=camera, depth_scale=depth_scale)
    frames = list(dataset.frames[:max_frames])
    if not frames:
        raise ValueError(f"dataset {os.fspath(dataset.root)!r} has no frames")
    ids = [f.name for f in frames]
    if len(set(ids)) != len(ids):
        raise ValueError(f"dataset {os.fspath(dataset.root)!r} has duplicate frame names")
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ValueError(f"output folder {os.fspath(out)!r} is occupied by a file")
    out.mkdir(parents=True, exist_ok=True)
    if progress is None:
        progress = sys.stderr.isatty()

    results = {}
    start = time.perf_counter()
    with tqdm(total=len(frames), unit="frame", desc="segmenting", disable=not progress, file=sys.stderr,
              dynamic_ncols=True) as bar:
        def record(result):
            results[result.id] = result
            bar.update()
            if on_result is not None:
                on_result(result)

        options = {"ply": ply, "glb": glb, "overwrite": overwrite}
        if workers == 1:
            for ref in frames:
                record(segment_frame(ref, out, config, **options))
        else:
            # spawn: native libraries (OpenMP, Open3D) are not fork-safe once loaded
            context = multiprocessing.get_context("spawn")
            with concurrent.futures.ProcessPoolExecutor(workers, mp_context=context) as pool:
                futures = {pool.submit(segment_frame, ref, out, config, **options): ref.name for ref in frames}
                try:
                    for future in concurrent.futures.as_completed(futures):
                        try:
                            record(future.result())
                        except concurrent.futures.process.BrokenProcessPool as e:
                            record(FrameResult(futures[future], "failed", f"worker process died: {e}"))
                except BaseException:
                    pool.shutdown(wait=True, cancel_futures=True)
                    raise
    summary = BatchSummary(os.fspath(dataset.root), out, [results[i] for i in ids], time.perf_counter() - start)
    write_json(out / SUMMARY_FILE, summary.to_dict())
    return summary
