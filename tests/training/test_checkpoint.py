import pytest
import torch

from macph.training.checkpoint import CheckpointError, load_checkpoint, save_checkpoint


def test_round_trip_and_prev_kept(tmp_path):
    path = tmp_path / "checkpoint.pt"
    save_checkpoint(path, {"a": torch.arange(3), "step": 1})
    save_checkpoint(path, {"a": torch.arange(4), "step": 2})
    state, used = load_checkpoint(path)
    assert used == path and state["step"] == 2 and state["a"].tolist() == [0, 1, 2, 3]
    prev, _ = load_checkpoint(path.with_name("checkpoint.pt.prev"), fallback=False)
    assert prev["step"] == 1


@pytest.mark.parametrize("damage", ["truncate", "flip", "garbage"])
def test_damaged_checkpoint_falls_back_to_previous(tmp_path, damage):
    path = tmp_path / "checkpoint.pt"
    save_checkpoint(path, {"step": 1})
    save_checkpoint(path, {"step": 2})
    blob = bytearray(path.read_bytes())
    if damage == "truncate":
        blob = blob[: len(blob) // 2]
    elif damage == "flip":
        blob[-5] ^= 0xFF
    else:
        blob = bytearray(b"not a checkpoint")
    path.write_bytes(bytes(blob))
    with pytest.raises(CheckpointError, match="checkpoint"):
        load_checkpoint(path, fallback=False)
    state, used = load_checkpoint(path)
    assert state["step"] == 1 and used.name == "checkpoint.pt.prev"


def test_both_damaged_is_a_clear_error(tmp_path):
    path = tmp_path / "checkpoint.pt"
    path.write_bytes(b"x")
    path.with_name("checkpoint.pt.prev").write_bytes(b"y")
    with pytest.raises(CheckpointError, match="previous checkpoint is unusable"):
        load_checkpoint(path)


def test_unknown_format_version(tmp_path):
    import struct

    from macph.training.checkpoint import MAGIC

    path = tmp_path / "c.pt"
    save_checkpoint(path, {"x": 1})
    blob = bytearray(path.read_bytes())
    blob[len(MAGIC) : len(MAGIC) + 4] = struct.pack("<I", 99)
    path.write_bytes(bytes(blob))
    with pytest.raises(CheckpointError, match="format version 99"):
        load_checkpoint(path, fallback=False)
