"""Saving and loading runs."""

from __future__ import annotations

import numpy as np
import pytest

import boundtrack as bt


def test_round_trip(tmp_path, arm2, paper_gains):
    run = bt.simulate(bt.make_controller("liu_zhu", arm2, paper_gains), bt.paper_trajectory(), 0.2)
    path = run.save(tmp_path / "r.npz")
    back = bt.load_run(path)
    for k in ("t", "q", "v", "q_des", "e", "xi", "tau"):
        np.testing.assert_array_equal(getattr(back, k), getattr(run, k))
    assert back.metadata["controller"] == run.metadata["controller"]
    assert back.joint_names == ["joint1", "joint2"]


def test_load_rejects_non_runs(tmp_path):
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a zip")
    with pytest.raises(bt.InputError, match=r"bad.npz: not a .npz archive, so not a run saved by "
                       r"boundtrack \(9 bytes that are not a zip file\); runs are the .npz files "
                       r"that boundtrack track writes"):
        bt.load_run(bad)
    with pytest.raises(bt.InputError, match="no such run"):
        bt.load_run(tmp_path / "missing.npz")
    np.savez(tmp_path / "other.npz", x=np.zeros(3))
    with pytest.raises(bt.InputError, match="missing arrays"):
        bt.load_run(tmp_path / "other.npz")


@pytest.fixture(scope="module")
def run_bytes(tmp_path_factory, arm2, paper_gains) -> bytes:
    run = bt.simulate(bt.make_controller("liu_zhu", arm2, paper_gains), bt.paper_trajectory(),
                      0.05)
    return run.save(tmp_path_factory.mktemp("run") / "r.npz").read_bytes()


MADE_BY = "runs are the .npz files that boundtrack track writes (--out RUN.npz)"


def test_an_empty_file_is_said_to_be_empty(tmp_path):
    (tmp_path / "empty.npz").touch()
    with pytest.raises(bt.InputError) as err:
        bt.load_run(tmp_path / "empty.npz")
    assert str(err.value) == (f"{tmp_path / 'empty.npz'}: the file is empty (0 bytes), not a run "
                              f"saved by boundtrack; {MADE_BY}, as do boundtrack reproduce "
                              "(runs/<controller>.npz) and Run.save")


def test_a_truncated_run_is_said_to_be_truncated(tmp_path, run_bytes):
    cut = tmp_path / "cut.npz"
    cut.write_bytes(run_bytes[: len(run_bytes) // 2])
    with pytest.raises(bt.InputError) as err:
        bt.load_run(cut)
    msg = str(err.value)
    assert msg.startswith(f"{cut}: not a readable .npz run file: it is truncated "
                          f"({len(run_bytes) // 2} bytes, the end of the archive is missing")
    assert MADE_BY in msg and "zip file" not in msg


def test_a_damaged_run_and_a_npy_file_are_named_as_such(tmp_path, run_bytes):
    bad = bytearray(run_bytes)
    bad[len(bad) // 2] ^= 0xFF  # inside an array: the archive's checksum no longer holds
    (tmp_path / "bad.npz").write_bytes(bytes(bad))
    with pytest.raises(bt.InputError, match=r"bad.npz: not a readable .npz run file: the archive "
                       r"is damaged \(Bad CRC-32 for file '\w+.npy'\)"):
        bt.load_run(tmp_path / "bad.npz")
    with open(tmp_path / "one.npz", "wb") as fh:
        np.save(fh, np.zeros(3))
    with pytest.raises(bt.InputError, match=r"one.npz: one numpy array \(.npy, as numpy.save "
                       r"writes\), not a run saved by boundtrack"):
        bt.load_run(tmp_path / "one.npz")


def test_a_npz_of_other_arrays_lists_what_it_holds(tmp_path):
    np.savez(tmp_path / "other.npz", positions=np.zeros(3), speeds=np.ones(3))
    with pytest.raises(bt.InputError) as err:
        bt.load_run(tmp_path / "other.npz")
    assert str(err.value).startswith(
        f"{tmp_path / 'other.npz'}: not a boundtrack run (missing arrays: t, q, q_des, e, xi, "
        f"tau, metadata): it holds positions, speeds; {MADE_BY}")


def test_a_run_missing_one_array_names_it(tmp_path, run_bytes):
    import io
    import zipfile

    whole = zipfile.ZipFile(io.BytesIO(run_bytes))
    with zipfile.ZipFile(tmp_path / "no_tau.npz", "w") as out:
        for info in whole.infolist():
            if info.filename != "tau.npy":
                out.writestr(info, whole.read(info))
    with pytest.raises(bt.InputError) as err:
        bt.load_run(tmp_path / "no_tau.npz")
    assert str(err.value).startswith(
        f"{tmp_path / 'no_tau.npz'}: not a boundtrack run (missing arrays: tau [N.m]): every run "
        "holds it, so the file was changed after boundtrack wrote it")


def test_a_run_built_by_hand_is_checked_as_a_run_file_is(tmp_path):
    """``bt.Run(...)`` with an array of another length or width, a 1-D q, text, or times that
    go back is refused naming the array, as load_run refuses such a file; before, it was kept,
    drawn into numpy's "x and y must have same first dimension", and saved to a file load_run
    could not read. A good one (and an empty one, what a run stopped at once keeps) is kept."""
    t, z = np.linspace(0.0, 1.0, 11), np.zeros((11, 2))
    good = dict(t=t, q=z, v=z, q_des=z, qd_des=z, e=z, xi=z, tau=z)
    for change, words in (({"q": np.zeros((10, 2))}, "Run: array 'q' has 10 samples, t has 11"),
                          ({"e": np.zeros((11, 3))}, "Run: array 'e' has 3 joints, q has 2"),
                          ({"q": np.zeros(11)}, "Run: array 'q' must be (samples, joints) = "
                                                "(N, n), got shape (11,)"),
                          ({"tau": "abc"}, "Run: tau is not an array of numbers"),
                          ({"t": t[::-1]}, "Run: t does not increase at sample 1")):
        with pytest.raises(bt.InputError) as info:
            bt.Run(**(good | change))
        assert str(info.value).startswith(words), str(info.value)
    run = bt.Run(**good)
    assert bt.load_run(run.save(tmp_path / "hand.npz")).t.tolist() == t.tolist()
    assert bt.Run(**{k: v[:0] for k, v in good.items()}).t.size == 0
