"""`nlosloc bench`: runs, writes its JSON, and rejects bad options."""

import json

from nlosloc.cli import main


def test_bench_simulate_writes_json(tmp_path):
    out = tmp_path / "b.json"
    assert main(["bench", "--only", "simulate", "--repeat", "1", "--json", str(out)]) == 0
    res = json.loads(out.read_text())["simulate"]
    assert res["baseline"]["mics"] == 8
    assert res["baseline"]["events"] == 3
    assert [r["reflection_order"] for r in res["by_order"]] == [0, 1, 2, 3]
    assert all(r["seconds"] > 0 for r in res["by_mics"])


def test_bench_bad_options_exit_2(capsys):
    assert main(["bench", "--only", "nothing"]) == 2
    assert main(["bench", "--repeat", "0"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2
    assert all(e.startswith("nlosloc: error:") for e in err)
