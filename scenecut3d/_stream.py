"""Segment a stream of frames on several threads, results in input order (:meth:`SceneCut.stream`).

Each worker thread runs the whole pipeline on one frame, so consecutive frames overlap stage by
stage: while one thread waits on the boundary model or PCL (native code that releases the GIL),
another runs its hierarchy or scores. The frames are pulled from the input in the caller's thread,
only when a slot is free: at most ``buffer`` frames are pulled but not yet returned, so memory stays
flat on an endless stream and a lazy input is read no faster than it is segmented.
"""

from __future__ import annotations

import collections
import os
from concurrent.futures import ThreadPoolExecutor

from ._validate import positive_integer

__all__ = ["segment_stream", "default_stream_workers"]

_THREAD_PREFIX = "scenecut3d-stream"


def default_stream_workers() -> int:
    """Worker threads of :meth:`SceneCut.stream` by default: the CPU cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # no sched_getaffinity (macOS, Windows)
        return max(1, os.cpu_count() or 1)


def _name_frame(error: BaseException, index: int) -> BaseException:
    """``error`` with the stream index of its frame in its message (or, where the message is not
    plain text, in a note) and as ``error.frame_index``; its type and traceback are kept."""
    where = f"frame {index} of the stream"
    error.frame_index = index
    args = error.args
    if type(error).__str__ is BaseException.__str__ and len(args) == 1 and isinstance(args[0], str):
        error.args = (f"{where}: {args[0]}",)
    elif hasattr(error, "add_note"):
        error.add_note(f"raised by {where}")
    else:  # Python 3.10: no add_note; the attribute is kept, not printed
        error.__notes__ = [*getattr(error, "__notes__", []), f"raised by {where}"]
    return error


def check_stream_arguments(workers, buffer) -> tuple[int, int]:
    """``(workers, buffer)`` checked; ``workers`` None: :func:`default_stream_workers`, ``buffer`` None: ``workers + 1``."""
    workers = default_stream_workers() if workers is None else positive_integer(workers, "workers")
    buffer = workers + 1 if buffer is None else positive_integer(buffer, "buffer")
    return workers, buffer


def segment_stream(segment, frames, workers: int, buffer: int):
    """Yield ``segment(frame)`` for every frame of the iterable ``frames``, in order.

    ``workers`` threads segment at most ``buffer`` frames pulled from ``frames`` and not yet
    yielded. An exception, from ``frames`` itself (after the frames before it are yielded) or from
    segmenting a frame, names the frame's index (see :func:`_name_frame`) and ends the stream:
    frames not started are dropped, the running ones finish, and no thread is left behind.
    Closing the generator early does the same.
    """
    source = iter(frames)
    pending: collections.deque = collections.deque()
    pool = ThreadPoolExecutor(max_workers=workers, thread_name_prefix=_THREAD_PREFIX)
    index = 0
    exhausted = False
    input_error = None
    try:
        while True:
            while not exhausted and len(pending) < buffer:
                try:
                    frame = next(source)
                except StopIteration:
                    exhausted = True
                    break
                except Exception as e:  # the input's own failure: raised after the frames before it
                    exhausted, input_error = True, _name_frame(e, index)
                    break
                pending.append((index, pool.submit(segment, frame)))
                del frame  # the future holds it only until its worker is done
                index += 1
            if not pending:
                if input_error is not None:
                    raise input_error
                return
            done_index, future = pending.popleft()
            try:
                result = future.result()
            except Exception as e:
                raise _name_frame(e, done_index)  # its own cause and traceback kept
            del future
            yield result
            del result  # the caller holds what it keeps: not this generator
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
