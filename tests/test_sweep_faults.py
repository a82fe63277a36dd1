"""A resumed sweep never mixes two models: the fingerprint covers the contents of the files and
the package versions a member's result depends on, every part records it, and a folder whose
parts were computed from other inputs is refused naming the input that changed. The slow test
kills a sweep at random points, editing its URDF and TOML between some kills."""

from __future__ import annotations

import hashlib
import os
import random
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from boundtrack.errors import ConfigError
from boundtrack.sweep import evaluate_batch, load_sweep, member_factory, run_sweep
from boundtrack.sweep import inputs as sweep_inputs
from boundtrack.sweep.store import SweepStore

ROOT = Path(__file__).resolve().parent.parent
URDF = ROOT / "models" / "direct_drive_2dof.urdf"

SWEEP = """
[sweep]
name = "faults"
samples = {samples}
seed = 5
batch_size = 1

[setup]
duration = {duration}

[setup.robot]
path = "arm.urdf"

[base]
kp = [{kp1}, 4.0]
kd = [1.5, 0.5]

[random]
mass_error = {{ uniform = [-0.2, 0.2] }}
"""


def _setting(folder: Path, *, samples: int = 4, duration: float = 0.2, kp1: float = 4.5,
             mass2: float = 2.0) -> Path:
    """The sweep file and its URDF (link2's mass ``mass2`` [kg]) in ``folder``."""
    folder.mkdir(parents=True, exist_ok=True)
    text = URDF.read_text()
    assert '<mass value="2.0"/>' in text
    (folder / "arm.urdf").write_text(text.replace('<mass value="2.0"/>',
                                                  f'<mass value="{mass2!r}"/>'))
    path = folder / "sweep.toml"
    path.write_text(SWEEP.format(samples=samples, duration=duration, kp1=kp1))
    return path


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _run(path: Path, out: Path):  # type: ignore[no-untyped-def]
    return run_sweep(load_sweep(path), out, workers=0, progress=False, report=False)


def test_the_fingerprint_follows_file_contents_not_paths(tmp_path: Path) -> None:
    path = _setting(tmp_path / "a")
    spec = load_sweep(path)
    first = spec.fingerprint()
    recorded = spec.inputs()
    assert recorded["urdf"] == {"path": str(tmp_path / "a" / "arm.urdf"),
                                "sha256": _sha(tmp_path / "a" / "arm.urdf")}
    assert set(recorded) >= {"sweep file", "urdf", "boundtrack", "pinocchio", "numpy", "scipy",
                             "numba"}
    os.utime(tmp_path / "a" / "arm.urdf", (0, 0))  # a new date, the same bytes
    assert load_sweep(path).fingerprint() == first
    moved = _setting(tmp_path / "b")  # the same two files in another folder
    assert load_sweep(moved).fingerprint() == first
    _setting(tmp_path / "a", mass2=2.5)  # one mass edited in the URDF, the TOML untouched
    assert load_sweep(path).fingerprint() != first


def test_the_fingerprint_covers_a_csv_trajectory_and_package_versions(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = _setting(tmp_path)
    text = path.read_text().replace(
        "duration = 0.2", 'duration = 0.2\ntrajectory = { type = "spline", csv = "wp.csv" }', 1)
    path.write_text(text)
    csv = tmp_path / "wp.csv"
    csv.write_text("t,joint1,joint2\n0,0,0\n1,0.2,0.1\n2,0,0\n")
    first = load_sweep(path).fingerprint()
    csv.write_text("t,joint1,joint2\n0,0,0\n1,0.3,0.1\n2,0,0\n")
    second = load_sweep(path).fingerprint()
    assert second != first
    monkeypatch.setattr(sweep_inputs, "__version__", "99.0")
    assert load_sweep(path).fingerprint() != second
    monkeypatch.undo()
    monkeypatch.setenv("BOUNDTRACK_NUMBA", "0")  # the compiled kernels off: other last bits
    assert load_sweep(path).inputs()["numba"] == {"version": "off"}
    assert load_sweep(path).fingerprint() != second


def test_an_edited_urdf_is_named_and_the_folder_refused(tmp_path: Path) -> None:
    path = _setting(tmp_path)
    out = tmp_path / "out"
    before = _sha(tmp_path / "arm.urdf")
    first = _run(path, out)
    _setting(tmp_path, mass2=2.5)
    after = _sha(tmp_path / "arm.urdf")
    message = (f"the URDF arm.urdf changed since the parts in {out} were computed (sha256 "
               f"{before[:8]}.. -> {after[:8]}..): delete {out} or use another --out")
    with pytest.raises(ConfigError, match=re.escape(message)):
        _run(path, out)
    _setting(tmp_path, mass2=2.0)  # the edit undone: the parts are this model's again
    again = _run(path, out)
    assert (again.computed, again.reused) == (0, 4)
    pd.testing.assert_frame_equal(again.table, first.table, check_exact=True)


def test_parts_of_another_model_are_not_adopted_without_sweep_json(tmp_path: Path) -> None:
    path = _setting(tmp_path)
    out = tmp_path / "out"
    _run(path, out)
    (out / "sweep.json").unlink()
    (out / "results.parquet").unlink()
    old = _sha(tmp_path / "arm.urdf")
    _setting(tmp_path, mass2=3.0, kp1=5.0)  # the TOML and the URDF both edited
    new = _sha(tmp_path / "arm.urdf")
    with pytest.raises(ConfigError) as info:
        _run(path, out)
    text = str(info.value)
    assert f"the URDF arm.urdf changed since the parts in {out} were computed (sha256 " \
           f"{old[:8]}.. -> {new[:8]}..)" in text
    assert "the sweep file sweep.toml changed too (sha256 " in text
    assert not (out / "sweep.json").exists()  # nothing adopted, nothing written
    # a part that records no fingerprint (another program's parquet) is refused as well
    shutil.rmtree(out)
    _run(path, out)
    (out / "sweep.json").unlink()
    part = sorted((out / "parts").glob("part-*.parquet"))[0]
    pd.read_parquet(part).to_parquet(part, index=False)  # the rows, without boundtrack's stamp
    with pytest.raises(ConfigError, match=re.escape(f"{part} records no sweep fingerprint")):
        _run(path, out)


def test_a_file_edited_while_the_sweep_runs_stops_it(tmp_path: Path) -> None:
    path = _setting(tmp_path)
    spec = load_sweep(path)
    started = spec.inputs()
    members = member_factory(spec).all()
    assert evaluate_batch(spec, members[:1], started)  # unchanged: rows
    old = _sha(tmp_path / "arm.urdf")
    _setting(tmp_path, mass2=2.5)
    message = (f"the URDF arm.urdf (sha256 {old[:8]}.. -> {_sha(tmp_path / 'arm.urdf')[:8]}..):"
               " not what the sweep started with")
    with pytest.raises(ConfigError, match=re.escape(message)):
        evaluate_batch(spec, members[:1], started)


def test_a_truncated_part_is_recomputed_and_said_so(tmp_path: Path, capsys) -> None:
    path = _setting(tmp_path)
    out = tmp_path / "out"
    first = _run(path, out)
    part = out / "parts" / "part-0000002-0000002.parquet"
    data = part.read_bytes()
    part.write_bytes(data[: len(data) // 2])
    capsys.readouterr()
    again = _run(path, out)
    err = capsys.readouterr().err
    assert (again.computed, again.reused) == (1, 3)
    assert f"boundtrack sweep: {part}: not a readable part (" in err
    assert "moved to corrupt-part-0000002-0000002.parquet, its members are computed again" in err
    assert (out / "parts" / "corrupt-part-0000002-0000002.parquet").read_bytes() == \
        data[: len(data) // 2]
    pd.testing.assert_frame_equal(again.table, first.table, check_exact=True)


# -- fault injection -----------------------------------------------------------------------------


def _start(path: Path, out: Path) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "boundtrack.cli", "sweep", str(path), "--out", str(out),
         "--workers", "0", "--no-progress"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )


def _parts(out: Path) -> int:
    return len(list((out / "parts").glob("part-*.parquet"))) if (out / "parts").is_dir() else 0


@pytest.mark.slow
def test_random_kills_and_edits_never_mix_two_models(tmp_path: Path) -> None:
    """>= 20 kills (SIGKILL and SIGTERM) at random points of a sweep, the URDF's mass or the
    TOML's gain toggled between some of them (each edit made while parts are on disk, so the
    next start must refuse). Every start either resumes, and a finished table must then equal
    an uninterrupted run of the inputs of that moment, or is refused naming the change, after
    which the folder is deleted as the message says."""
    rng = random.Random(20240611)
    folder, out = tmp_path / "setting", tmp_path / "out"
    setting = {"mass2": 2.0, "kp1": 4.5}
    toggles = {"mass2": (2.0, 2.5), "kp1": (4.5, 5.0)}
    path = _setting(folder, samples=16, duration=0.3, **setting)
    references: dict[tuple[float, float], pd.DataFrame] = {}

    def reference() -> pd.DataFrame:
        key = (setting["mass2"], setting["kp1"])
        if key not in references:
            references[key] = _run(path, tmp_path / f"reference-{len(references)}").table
        return references[key]

    kills = refusals = finished = edits = 0
    next_edit, pending = 3, False  # pending: inputs edited under parts, not yet refused
    for _ in range(300):  # until 20 kills: on a fast machine many starts finish first
        if kills >= 20 and edits >= 3 and not pending:
            break
        if kills >= next_edit and not pending and _parts(out):  # toggle one input
            key = rng.choice(sorted(toggles))
            a, b = toggles[key]
            setting[key] = b if setting[key] == a else a
            _setting(folder, samples=16, duration=0.3, **setting)
            edits += 1
            next_edit, pending = kills + rng.randint(2, 5), True
        before = _parts(out)
        proc = _start(path, out)
        time.sleep(rng.uniform(0.3, 5.0))  # [s] before the kill: import, resume, batches
        if proc.poll() is None:
            proc.send_signal(rng.choice([signal.SIGKILL, signal.SIGTERM]))
            kills += 1
        _, err = proc.communicate(timeout=120)
        assert "Traceback" not in err, err
        if proc.returncode == 2:  # refused: it names what changed, and how to go on
            assert pending, err
            assert re.search(r"(the URDF arm\.urdf|the sweep file sweep\.toml) changed since "
                             r"the parts in .* were computed \(sha256 \w{8}\.\. -> \w{8}\.\.\)",
                             err), err
            assert f"delete {out} or use another --out" in err, err
            refusals, pending = refusals + 1, False
            shutil.rmtree(out)
            continue
        # killed before it read the folder, or resumed: never on parts of other inputs
        assert not (pending and (proc.returncode == 0 or _parts(out) > before)), \
            "parts of the previous inputs were adopted"
        if proc.returncode == 0:  # it got to the end before the kill: check it, start afresh
            table = pd.read_parquet(out / "results.parquet")
            pd.testing.assert_frame_equal(table, reference(), check_exact=True)
            finished += 1
            shutil.rmtree(out)
        else:
            assert proc.returncode in (130, -signal.SIGKILL, -signal.SIGTERM), (
                proc.returncode, err)
    print(f"\nsweep fault injection: {kills} kills, {edits} edits (each refused: "
          f"{refusals}), {finished} runs finished before their kill")
    assert kills >= 20 and refusals == edits >= 3, (kills, refusals, edits)
    proc = _start(path, out)  # the last start resumes to the end
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err
    table = pd.read_parquet(out / "results.parquet")
    pd.testing.assert_frame_equal(table, reference(), check_exact=True)
    done = SweepStore(out, load_sweep(path).fingerprint(), "faults", 16).done()
    assert done == set(range(16))
