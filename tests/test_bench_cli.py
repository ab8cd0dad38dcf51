"""`nlosloc bench`: runs, writes its JSON, and rejects bad options."""

import json

import pytest

from nlosloc.cli import main


@pytest.mark.slow
def test_bench_simulate_writes_json(tmp_path):
    out = tmp_path / "b.json"
    assert main(["bench", "--only", "simulate", "--repeat", "1", "--json", str(out)]) == 0
    res = json.loads(out.read_text())["simulate"]
    assert res["baseline"]["mics"] == 8
    assert res["baseline"]["events"] == 3
    assert [r["reflection_order"] for r in res["by_order"]] == [0, 1, 2, 3]
    # the chamber's geometry: its four free wall ends diffract at order 0, and each, with the
    # two ends of the other screen, makes an edge pair (8); from order 1 the reflector adds
    # one specular, four wall-then-edge / edge-then-wall paths and eight wall-then-pair /
    # pair-then-wall paths, and no higher-order path exists between two parallel-free walls
    # (BENCHMARKS.md)
    assert [r["paths"] for r in res["by_order"]] == [12.0, 25.0, 25.0, 25.0]
    assert [r["diffraction_paths"] for r in res["by_order"]] == [12.0, 24.0, 24.0, 24.0]
    # every microphone gets the same paths, whatever their number
    assert [(r["mics"], r["paths"]) for r in res["by_mics"]] == [(4, 25.0), (8, 25.0), (16, 25.0)]
    assert all(0 < r["seconds"] < 60 for r in res["by_order"] + res["by_mics"])


def test_bench_bad_options_exit_2(capsys):
    assert main(["bench", "--only", "nothing"]) == 2
    assert main(["bench", "--repeat", "0"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2
    assert all(e.startswith("nlosloc: error:") for e in err)
