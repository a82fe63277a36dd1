"""benchmarks/run.py writes under results/ and leaves the committed record alone unless told;
the user-facing table names its figures without internal labels."""

from __future__ import annotations

import importlib.util
import json
import re
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parent.parent / "benchmarks"


@pytest.fixture(scope="module")
def bench():
    spec = importlib.util.spec_from_file_location("boundtrack_benchmarks_run", BENCH / "run.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_a_run_writes_under_results_and_update_rewrites_the_record(bench, tmp_path, monkeypatch,
                                                                   capsys):
    record = tmp_path / "committed" / "results.json"
    record.parent.mkdir()
    record.write_text('{"kept": true}\n')
    monkeypatch.setattr(bench, "TRACKED", record)
    monkeypatch.chdir(tmp_path)
    assert bench.main(["--only", ""]) == 0  # no section: only the machine is recorded
    written = tmp_path / "results" / "benchmarks" / "results.json"
    assert json.loads(written.read_text())["sections"] == {}
    assert record.read_text() == '{"kept": true}\n'
    assert "wrote results/benchmarks/results.json" in capsys.readouterr().out

    assert bench.main(["--only", "", "--update"]) == 0
    assert record.read_text() == written.read_text()
    assert f"wrote {record} (--update)" in capsys.readouterr().out


def test_the_performance_table_has_no_internal_labels(bench):
    names = re.findall(r'_target\(\s*f?"([^"]*)"', (BENCH / "run.py").read_text())
    assert len(names) >= 10
    assert not [n for n in names if re.search(r"issue|\(#", n, re.IGNORECASE)]
    table = bench.markdown_table(json.loads((BENCH / "results.json").read_text()))
    assert "issue" not in table.lower()
    # the README shows the committed record's table as printed
    readme = (BENCH.parent / "README.md").read_text()
    assert table in readme
