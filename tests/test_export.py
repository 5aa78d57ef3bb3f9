"""Export stage (scenecut3d.export): PNG/JSON writers, atomic replacement, save_images."""

from __future__ import annotations

import json
import os
from types import SimpleNamespace

import numpy as np
import pytest
from PIL import Image

from scenecut3d.export import atomic_path, save_images, write_json, write_png
from scenecut3d.frame import read_image


def read_png(path):
    with Image.open(path) as image:
        return image.mode, np.array(image)


def listing(folder):
    return sorted(os.listdir(folder))


# -- round trips -----------------------------------------------------------------------------------


def test_png_round_trips(tmp_path):
    rng = np.random.default_rng(0)
    grey = rng.integers(0, 256, size=(7, 9), dtype=np.uint8)
    rgb = rng.integers(0, 256, size=(7, 9, 3), dtype=np.uint8)
    assert write_png(tmp_path / "grey.png", grey) == tmp_path / "grey.png"
    write_png(str(tmp_path / "rgb.png"), rgb)  # str paths too
    mode, back = read_png(tmp_path / "grey.png")
    assert mode == "L"
    np.testing.assert_array_equal(back, grey)
    mode, back = read_png(tmp_path / "rgb.png")
    assert mode == "RGB"
    np.testing.assert_array_equal(back, rgb)
    assert listing(tmp_path) == ["grey.png", "rgb.png"]


def test_16_bit_label_png_round_trip(tmp_path):
    labels = np.array([[0, 1, 255], [256, 4096, 65535]], dtype=np.uint16)
    write_png(tmp_path / "labels.png", labels)
    back = read_image(tmp_path / "labels.png")  # the package's own reader
    assert back.dtype == np.uint16
    np.testing.assert_array_equal(back, labels)
    mode, _ = read_png(tmp_path / "labels.png")
    assert mode.startswith("I")


@pytest.mark.parametrize("image", [
    np.zeros((4, 4), dtype=np.float32),
    np.zeros((4, 4), dtype=np.int32),
    np.zeros((4, 4, 3), dtype=np.uint16),
    np.zeros(4, dtype=np.uint8),
    np.zeros((2, 4, 4, 3), dtype=np.uint8),
])
def test_png_rejects_other_images(tmp_path, image):
    with pytest.raises(TypeError):
        write_png(tmp_path / "x.png", image)
    assert listing(tmp_path) == []


def test_json_round_trip(tmp_path):
    data = {"name": "täble — top", "n": 3, "planes": [[0.1, -0.9, 0.4, 1.75]], "nested": {"ok": True, "none": None}}
    path = write_json(tmp_path / "summary.json", data)
    assert path == tmp_path / "summary.json"
    assert json.loads(path.read_text(encoding="utf-8")) == data
    assert listing(tmp_path) == ["summary.json"]


def test_writers_replace_an_existing_file(tmp_path):
    write_json(tmp_path / "a.json", {"v": 1})
    write_json(tmp_path / "a.json", {"v": 2})
    assert json.loads((tmp_path / "a.json").read_text()) == {"v": 2}
    write_png(tmp_path / "a.png", np.zeros((2, 2), np.uint8))
    write_png(tmp_path / "a.png", np.full((3, 3), 9, np.uint8))
    np.testing.assert_array_equal(read_png(tmp_path / "a.png")[1], np.full((3, 3), 9))
    assert listing(tmp_path) == ["a.json", "a.png"]


# -- atomicity -------------------------------------------------------------------------------------


@pytest.fixture
def failing_png_save(monkeypatch):
    """PIL's save writes half a file, then fails."""

    def save(self, fp, *args, **kwargs):
        with open(fp, "wb") as f:
            f.write(b"\x89PNG\r\n\x1a\n partial")
        raise OSError("disk full")

    monkeypatch.setattr(Image.Image, "save", save)


def test_failed_png_write_leaves_nothing(tmp_path, failing_png_save):
    with pytest.raises(OSError, match="disk full"):
        write_png(tmp_path / "labels.png", np.zeros((4, 4), np.uint16))
    assert listing(tmp_path) == []


def test_failed_png_write_keeps_the_old_file(tmp_path, monkeypatch):
    target = tmp_path / "overlay.png"
    write_png(target, np.full((5, 6, 3), 77, np.uint8))
    before = target.read_bytes()

    def save(self, fp, *args, **kwargs):
        with open(fp, "wb") as f:
            f.write(b"partial")
        raise KeyboardInterrupt  # not only Exceptions: an interrupt mid-write is cleaned up too

    monkeypatch.setattr(Image.Image, "save", save)
    with pytest.raises(KeyboardInterrupt):
        write_png(target, np.zeros((5, 6, 3), np.uint8))
    assert target.read_bytes() == before
    assert listing(tmp_path) == ["overlay.png"]


def test_failed_json_write_leaves_nothing_and_keeps_the_old_file(tmp_path, monkeypatch):
    with pytest.raises(TypeError):
        write_json(tmp_path / "new.json", {"bad": object()})  # not JSON-serialisable
    assert listing(tmp_path) == []

    target = tmp_path / "segments.json"
    write_json(target, {"n": 1})
    before = target.read_bytes()

    def dumps(*args, **kwargs):
        raise RuntimeError("serialiser crashed")

    monkeypatch.setattr(json, "dumps", dumps)
    with pytest.raises(RuntimeError, match="serialiser crashed"):
        write_json(target, {"n": 2})
    assert target.read_bytes() == before
    assert listing(tmp_path) == ["segments.json"]


def test_atomic_path_writes_beside_the_target(tmp_path):
    target = tmp_path / "out.bin"
    with atomic_path(target) as tmp:
        assert tmp.parent == tmp_path and tmp != target
        assert not target.exists()
        tmp.write_bytes(b"done")
    assert target.read_bytes() == b"done"
    assert listing(tmp_path) == ["out.bin"]


def test_missing_output_folder_raises_value_error(tmp_path):
    missing = tmp_path / "no" / "such" / "folder"
    with pytest.raises(ValueError, match="does not exist"):
        write_png(missing / "a.png", np.zeros((2, 2), np.uint8))
    with pytest.raises(ValueError, match="does not exist"):
        write_json(missing / "a.json", {})
    assert listing(tmp_path) == []  # nothing created on the way


# -- save_images on a real segmentation ------------------------------------------------------------


def test_save_images_writes_the_three_files(tmp_path, small_segmentation):
    seg = small_segmentation
    folder = tmp_path / "nested" / "out"  # created as needed
    paths = save_images(seg, folder)
    assert set(paths) == {"labels", "overlay", "summary"}
    assert listing(folder) == ["labels.png", "overlay.png", "segments.json"]

    labels = read_image(paths["labels"])
    assert labels.dtype == np.uint16
    np.testing.assert_array_equal(labels, seg.labels)

    mode, overlay = read_png(paths["overlay"])
    assert mode == "RGB" and overlay.shape == (*seg.labels.shape, 3)
    np.testing.assert_array_equal(overlay, seg.overlay())

    summary = json.loads(paths["summary"].read_text(encoding="utf-8"))
    assert len(summary["segments"]) == len(seg) > 1
    assert summary["n_planes"] + summary["n_objects"] == len(seg)
    assert (summary["width"], summary["height"]) == (seg.labels.shape[1], seg.labels.shape[0])
    assert [s["id"] for s in summary["segments"]] == list(range(1, len(seg) + 1))
    ids, counts = np.unique(seg.labels, return_counts=True)
    by_id = dict(zip(ids.tolist(), counts.tolist()))
    assert all(s["pixel_count"] == by_id.get(s["id"], 0) for s in summary["segments"])


def test_save_images_refuses_more_than_16_bit_labels(tmp_path):
    too_many = SimpleNamespace(labels=np.array([[0, 70_000]], dtype=np.int32))
    with pytest.raises(ValueError, match="65535"):
        save_images(too_many, tmp_path)
    assert listing(tmp_path) == []
