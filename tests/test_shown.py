"""What ``track`` prints: every number with its unit, in the units of the joint and the law."""

from __future__ import annotations

from pathlib import Path

import pytest

from boundtrack.cli.main import main

ROOT = Path(__file__).resolve().parent.parent
DATA = Path(__file__).parent / "data"


def _gain_lines(out: str) -> dict[str, str]:
    """The setting's gain lines by gain symbol ("K_p", ..., "U")."""
    lines = [ln.strip() for ln in out.splitlines() if ln.startswith("  ") and " = " in ln]
    return {ln.split()[0]: ln for ln in lines}


def test_track_prints_each_gain_in_its_unit_on_a_prismatic_joint(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """scara.urdf's quill slides: K_e is in 1/m and K_xi in s/m there (1/rad, s/rad on the
    turning joints), as K_p is in N; K_e and K_xi used to be printed without a unit."""
    assert main(["track", "--robot", str(DATA / "scara.urdf"), "--duration", "0.05",
                 "--no-progress", "--out", str(tmp_path / "run.npz")]) == 0
    gains = _gain_lines(capsys.readouterr().out)
    assert gains["K_p"].startswith("K_p [N.m; N on quill]")
    assert gains["K_e"].startswith("K_e [1/rad; 1/m on quill]")
    assert gains["K_xi"].startswith("K_xi [s/rad; s/m on quill]")
    assert gains["U"].startswith("U [1/s]")
    assert len({ln.index(" = ") for ln in gains.values()}) == 1  # the values in one column


def test_track_prints_the_gains_of_computed_torque_in_its_units(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """computed_torque reads K_p in 1/s^2 and K_d in 1/s, not N.m."""
    text = (ROOT / "examples" / "paper_2dof.toml").read_text()
    path = tmp_path / "ct.toml"
    text = text.replace('controller = "liu_zhu"', 'controller = "computed_torque"').replace(
        "clip = false", "clip = true")  # its start takes more than tau_M
    path.write_text(text.replace("ke = [3.0, 2.0]", "").replace("kxi = [3.0, 2.0]", ""))
    assert main(["track", str(path), "--duration", "0.05", "--no-progress",
                 "--out", str(tmp_path / "run.npz")]) == 0
    gains = _gain_lines(capsys.readouterr().out)
    assert gains["K_p"].startswith("K_p [1/s^2]") and gains["K_d"].startswith("K_d [1/s]")
    assert gains["K_e"] == "K_e [1/rad]   = [1. 1.]"
