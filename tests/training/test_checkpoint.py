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


def write_format1(path, state) -> None:  # noqa: ANN001
    """A checkpoint as macph wrote it before format 2: the state pickled as it is (numpy arrays, objects)."""
    import hashlib
    import io
    import struct

    from macph.training.checkpoint import MAGIC

    buf = io.BytesIO()
    torch.save(state, buf)
    payload = buf.getvalue()
    path.write_bytes(MAGIC + struct.pack("<I", 1) + hashlib.sha256(payload).digest() + payload)


def test_numpy_arrays_round_trip_through_a_weights_only_payload(tmp_path):
    import io

    import numpy as np

    from macph.training.checkpoint import _HEADER

    arrays = {
        "f32": np.arange(6, dtype=np.float32).reshape(2, 3),
        "u64": np.array([2**63 + 5], dtype=np.uint64),
        "bool": np.array([True, False]),
        "strided": np.arange(10.0)[::-2],  # negative strides: copied to a contiguous array
        "scalar": np.float64(2.5),
    }
    path = tmp_path / "c.pt"
    save_checkpoint(path, {"rng": {"state": 2**100}, "nested": [arrays, (np.int64(7), "x")]})
    state, _ = load_checkpoint(path)
    got = state["nested"][0]
    for key in ("f32", "u64", "bool", "strided"):
        assert got[key].dtype == arrays[key].dtype and np.array_equal(got[key], arrays[key])
        assert got[key].flags.writeable
    assert got["scalar"] == 2.5 and type(got["scalar"]) is float
    assert state["nested"][1] == (7, "x") and state["rng"]["state"] == 2**100
    # the payload itself needs no unpickling of arbitrary objects
    raw = path.read_bytes()[_HEADER:]
    assert torch.load(io.BytesIO(raw), weights_only=True)["nested"][0]["f32"]["__ndarray__"].shape == (2, 3)


class _Payload:
    """Unpickling this runs code: what a weights-only load must refuse."""

    ran = False

    def __reduce__(self):  # noqa: ANN204
        return (_Payload._run, ())

    @staticmethod
    def _run():  # noqa: ANN205
        _Payload.ran = True
        return "ran"


def test_a_format2_file_that_would_run_code_is_refused(tmp_path):
    path = tmp_path / "c.pt"
    save_checkpoint(path, {"x": _Payload()})  # written, but the reader must not execute it
    _Payload.ran = False
    with pytest.raises(CheckpointError, match="could not be read"):
        load_checkpoint(path, fallback=False)
    assert not _Payload.ran


def test_format1_files_are_still_read_in_full_with_a_note(tmp_path, capsys):
    import numpy as np

    path = tmp_path / "c.pt"
    write_format1(path, {"a": np.arange(3), "blob": b"\x00\x01"})
    state, _ = load_checkpoint(path, fallback=False)
    assert state["a"].tolist() == [0, 1, 2] and state["blob"] == b"\x00\x01"
    assert "format-1 checkpoint" in capsys.readouterr().err
