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
    with pytest.raises(bt.InputError, match="not a readable"):
        bt.load_run(bad)
    with pytest.raises(bt.InputError, match="no such run"):
        bt.load_run(tmp_path / "missing.npz")
    np.savez(tmp_path / "other.npz", x=np.zeros(3))
    with pytest.raises(bt.InputError, match="missing arrays"):
        bt.load_run(tmp_path / "other.npz")
