"""Checkpoints and text files: atomic writes, one-line errors for missing/corrupt/incompatible files."""

import os

import pytest
import torch

import sdax.checkpoint as ckpt
from sdax.checkpoint import (
    FORMAT_VERSION,
    REQUIRED_KEYS,
    CheckpointError,
    capture_rng_state,
    checkpoint_path,
    latest_checkpoint,
    load_checkpoint,
    restore_rng_state,
    save_checkpoint,
)
from sdax.files import write_text_atomic


def _state(iteration, value):
    state = {k: {} for k in REQUIRED_KEYS}
    state.update(format_version=FORMAT_VERSION, iteration=iteration, actor={"w": torch.full((3,), value)})
    return state


def test_round_trip_and_latest(tmp_path):
    save_checkpoint(checkpoint_path(tmp_path, 2), _state(2, 2.0))
    save_checkpoint(checkpoint_path(tmp_path, 10), _state(10, 10.0))
    assert latest_checkpoint(tmp_path).name == "ckpt_000010.pt"
    assert torch.equal(load_checkpoint(latest_checkpoint(tmp_path))["actor"]["w"], torch.full((3,), 10.0))
    assert not list(tmp_path.glob("*.tmp"))


def test_interrupted_write_leaves_the_previous_checkpoint_loadable(tmp_path, monkeypatch):
    path = checkpoint_path(tmp_path, 1)
    save_checkpoint(path, _state(1, 1.0))

    def crash(src, dst):  # the process dies after writing the tmp file, before the rename
        raise KeyboardInterrupt

    monkeypatch.setattr(ckpt.os, "replace", crash)
    with pytest.raises(KeyboardInterrupt):
        save_checkpoint(path, _state(1, 99.0))
    monkeypatch.undo()
    assert (tmp_path / "ckpt_000001.pt.tmp").exists()
    assert torch.equal(load_checkpoint(path)["actor"]["w"], torch.full((3,), 1.0))
    # a half-written tmp of a later iteration is ignored as well
    (tmp_path / "ckpt_000002.pt.tmp").write_bytes(b"PK\x03\x04 truncated")
    assert latest_checkpoint(tmp_path) == path


@pytest.mark.parametrize(
    "content, fragment",
    [
        (None, "no checkpoint at"),
        (b"this is not a torch file", "cannot read checkpoint"),
        (b"", "cannot read checkpoint"),
    ],
)
def test_unreadable_files_raise_one_line(tmp_path, content, fragment):
    path = tmp_path / "ckpt_000001.pt"
    if content is not None:
        path.write_bytes(content)
    with pytest.raises(CheckpointError) as info:
        load_checkpoint(path)
    assert fragment in str(info.value) and "\n" not in str(info.value)


def test_truncated_checkpoint_raises(tmp_path):
    path = save_checkpoint(tmp_path / "ckpt_000001.pt", _state(1, 1.0))
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(CheckpointError, match="cannot read checkpoint"):
        load_checkpoint(path)


def test_incompatible_checkpoints(tmp_path):
    torch.save({"weights": 1}, tmp_path / "a.pt")
    with pytest.raises(CheckpointError, match="missing format_version"):
        load_checkpoint(tmp_path / "a.pt")
    torch.save([1, 2], tmp_path / "b.pt")
    with pytest.raises(CheckpointError, match="not an sdax checkpoint"):
        load_checkpoint(tmp_path / "b.pt")
    state = _state(1, 1.0)
    state["format_version"] = FORMAT_VERSION + 1
    save_checkpoint(tmp_path / "c.pt", state)
    with pytest.raises(CheckpointError, match="checkpoint format"):
        load_checkpoint(tmp_path / "c.pt")
    with pytest.raises(CheckpointError, match="no checkpoint"):
        latest_checkpoint(tmp_path / "empty")


def test_rng_state_round_trip():
    import random

    import numpy as np

    state = capture_rng_state("cpu")
    first = (torch.rand(3), np.random.rand(), random.random())
    restore_rng_state(state, "cpu")
    second = (torch.rand(3), np.random.rand(), random.random())
    assert torch.equal(first[0], second[0]) and first[1:] == second[1:]
    assert os.path.basename(str(checkpoint_path("x", 7))) == "ckpt_000007.pt"


def test_write_text_atomic_keeps_the_old_file_when_the_rename_fails(tmp_path, monkeypatch):
    """A run folder's JSON files: the new text or the old one, and no .tmp left, also when writing fails."""
    path = tmp_path / "config.json"
    write_text_atomic(path, '{"a": 1}')
    assert path.read_text() == '{"a": 1}'

    def fail(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", fail)
    with pytest.raises(OSError, match="disk full"):
        write_text_atomic(path, '{"a": 2}')
    assert path.read_text() == '{"a": 1}'
    assert [p.name for p in tmp_path.iterdir()] == ["config.json"]
