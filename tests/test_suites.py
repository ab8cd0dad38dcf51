"""Benchmark suites: cases, truth, one case end to end, summaries and the CLI."""

import json

import numpy as np
import pytest

from nlosloc.bench.recording import EventTruth, TruePath
from nlosloc.bench.report import markdown_table, summarize
from nlosloc.bench.suites import Case, case_scene, event_truths, run_case, suite_cases, suite_names
from nlosloc.cli import main
from nlosloc.sim.scene import load_scene
from simcache import simulated_copy as _sim


def test_suites_have_their_cases():
    assert suite_names() == (
        "chamber",
        "corridor",
        "corridor-target",
        "noisy",
        "los",
        "rooms",
        "sources",
        "arrays",
        "pra-reverb",
        "fullwave",
    )
    src = suite_cases("sources")
    assert len(src) == 45
    assert {c.source for c in src} == {
        "ricker:1000",
        "gabor:1000:2",
        "voice",
        "clap",
        None,
    }
    assert sum(c.mems for c in src) == 9
    arr = suite_cases("arrays")
    assert len(arr) == 100
    assert {c.sample_rate for c in arr} == {16000.0, 48000.0}
    assert {c.array for c in arr} == {"square-32", "square-46", "ring6-46", "uma8", "ring8-49"}
    assert len(suite_cases("pra-reverb")) >= 20
    assert suite_cases("fullwave") == []  # no data folder: no case
    assert [c.seed for c in suite_cases("corridor-target")] == list(range(10))
    assert all(c.target is None for c in suite_cases("corridor-target"))
    assert len(suite_cases("chamber")) == 27
    assert len(suite_cases("rooms")) >= 50
    assert len({c.target for c in suite_cases("corridor")}) >= 4
    assert all(c.noise_db == 10.0 for c in suite_cases("noisy"))
    with pytest.raises(ValueError, match="suite: expected one of"):
        suite_cases("attic")


def test_case_moves_the_target_and_raises_the_noise():
    base = load_scene("corridor")
    sc = case_scene(Case("corridor", "corridor", 3, (6.6, 4.0), 10.0))
    assert sc.seed == 3
    assert [tuple(e.position[:2]) for e in sc.events] == [(6.6, 4.0)] * len(base.events)
    assert sc.noise_rms == pytest.approx(base.noise_rms * 10**0.5)


def test_case_changes_the_source_array_rate_and_channels():
    sc = case_scene(Case("sources", "chamber:4", 0, source="gabor:1000:2"))
    assert (sc.source.signal, sc.source.frequency, sc.source.cycles) == ("gabor", 1000.0, 2.0)
    sc = case_scene(Case("arrays", "rooms:0", 0, array="uma8", sample_rate=16000.0, mems=True))
    assert sc.array.shape == (7, 3)
    assert sc.sample_rate == 16000.0
    assert sc.channels.gain_db_std == 0.5
    assert Case("arrays", "chamber:2", 0, array="uma8", sample_rate=16000.0, mems=True).name == (
        "chamber:2@0 uma8 16 kHz MEMS"
    )
    with pytest.raises(ValueError, match="case source"):
        case_scene(Case("sources", "chamber:4", 0, source="ricker"))


@pytest.mark.parametrize(("k", "angle"), [(1, -20.0), (4, 20.0), (8, 65.0)])
def test_truth_angle_is_the_scene_documented_nlos_angle(k, angle):
    t = event_truths(_sim(f"chamber:{k}"))
    assert all(x.los == (k == 1) for x in t)
    # the chamber documents the angle seen from the robot's centre, to the degree
    assert t[0].nlos_angle_deg == pytest.approx(angle, abs=1.0)


def test_one_case_end_to_end():
    r = run_case(Case("los", "los", 0, (3.0, 0.5)))
    json.dumps(r)
    methods = {e["method"] for e in r["events"]}
    assert methods == {"physics", "paper", "direct-only", "visual-only"}
    phys = [e for e in r["events"] if e["method"] == "physics"]
    assert len(phys) == r["clicks"] == 3
    assert all(e["kind"] == "los" and e["truth_los"] for e in phys)
    assert phys[-1]["error_m"] < 0.1
    assert r["doa"]
    assert all(abs(d["ours_deg"]) < 3.0 for d in r["doa"])
    st = r["timing"]["physics"]["stages"]
    assert {"event detection", "beamforming", "arrival extraction"} <= set(st)
    assert {"perception", "auditory likelihood", "filter"} <= set(st)


def _fake(suite, method, errors, truth_los, angles, clicks):
    events = [
        {
            "method": method,
            "t": float(i),
            "click": i,
            "error_m": e,
            "kind": "los" if los else "nlos",
            "truth_los": los,
            "nlos_angle_deg": a,
            "snr_db": 20.0,
        }
        for i, (e, los, a) in enumerate(zip(errors, truth_los, angles, strict=True))
    ]
    timing = {
        method: {
            "total_s": 1.0,
            "events": len(events),
            "frames": 10,
            "stages": {
                "event detection": {"seconds": 0.02 * len(events), "calls": 1},
                "camera likelihood": {"seconds": 0.01, "calls": 10},
            },
        }
    }
    return {
        "case": {"suite": suite},
        "clicks": clicks,
        "events": events,
        "timing": timing,
        "doa": [],
    }


def test_summary_figures_by_hand():
    errs = [0.1, 0.2, 0.3, 0.4, 2.0]
    res = [
        _fake(
            "chamber",
            "physics",
            errs,
            [True, False, False, False, False],
            [-10.0, 5.0, 25.0, 45.0, 70.0],
            clicks=6,
        )
    ]
    s = summarize(res)
    m = s["suites"]["chamber"]["methods"]["physics"]
    assert m["n"] == 5
    assert m["median_m"] == pytest.approx(0.3)
    assert m["mean_m"] == pytest.approx(0.6)
    assert m["p90_m"] == pytest.approx(np.percentile(errs, 90))
    assert m["missed_clicks"] == 1
    assert m["gross_fraction"] == pytest.approx(0.2)
    assert m["nlos"]["median_m"] == pytest.approx(0.35)
    assert m["last_click"]["median_m"] == pytest.approx(2.0)
    assert [b["n"] for b in m["by_nlos_angle"]] == [1, 1, 1, 1, 1]
    assert s["suites"]["chamber"]["decisions"]["accuracy"] == 1.0
    t = s["timing"]["physics"]
    assert t["per_event_ms"]["event detection"] == pytest.approx(20.0)
    assert t["per_frame_ms"]["camera likelihood"] == pytest.approx(1.0)


def test_markdown_table():
    assert markdown_table(("a", "b"), [("1", "2")]) == "| a | b |\n|---|---|\n| 1 | 2 |"


def test_bench_cli_rejects_bad_options(capsys):
    assert main(["bench", "--only", "suites", "--suites", "attic"]) == 2
    assert "--suites: expected some of" in capsys.readouterr().err
    assert main(["bench", "--only", "everything"]) == 2
    assert main(["bench", "--jobs", "0"]) == 2


@pytest.mark.slow
def test_bench_cli_suites_quick(tmp_path):
    out = tmp_path / "b.json"
    md = tmp_path / "b.md"
    rc = main(
        [
            "bench",
            "--only",
            "suites",
            "--suites",
            "los",
            "--quick",
            "--json",
            str(out),
            "--markdown",
            str(md),
            "--plots",
            str(tmp_path / "figs"),
        ]
    )
    assert rc == 0
    data = json.loads(out.read_text())
    assert data["suites"]["summary"]["suites"]["los"]["methods"]["physics"]["n"] == 12
    assert "| suite | method |" in md.read_text()
    assert (tmp_path / "figs" / "error_cdf.png").stat().st_size > 10_000


def test_bench_cli_checks_outputs_before_running(tmp_path, capsys):
    afile = tmp_path / "a-file"
    afile.write_text("x")
    assert main(["bench", "--only", "suites", "--json", str(tmp_path / "no" / "b.json")]) == 2
    assert "no such folder" in capsys.readouterr().err
    assert main(["bench", "--only", "suites", "--plots", str(afile)]) == 2
    assert "not a folder" in capsys.readouterr().err


def _arrival(onset, azimuth, snr=20.0, level_db=None):
    from nlosloc.audio.arrivals import Arrival

    if level_db is None:
        return Arrival(onset, azimuth, None, 0.9, 1.0, snr)
    f = np.array([500.0, 1000.0, 2000.0])
    return Arrival(onset, azimuth, None, 0.9, 1.0, snr, f, np.asarray(level_db, dtype=float))


def test_paths_are_scored_against_the_arrivals_resolved():
    from types import SimpleNamespace

    from nlosloc.bench.arrivals import score_paths, summarize_paths
    from nlosloc.bench.recording import EventTruth, TruePath

    paths = [
        TruePath("diffraction", 1.010, 0.5, 3.4, 1),
        TruePath("reflection", 1.013, 2.0, 4.5, 1),
        TruePath("reflection", 1.016, -1.0, 5.5, 1),
        TruePath("reflection", 1.0165, 1.0, 5.6, 2),  # second order: never scored
    ]
    truth = [EventTruth(1.0, 3.0, 2.0, False, 40.0, paths)]
    yaw = 0.25
    # first arrival 0.1 ms late, 2 degrees off; the second 0.2 ms late; the third not resolved
    arrivals = [
        _arrival(1.0101, 0.5 - yaw + np.deg2rad(2.0)),
        _arrival(1.0132, 2.0 - yaw),
        _arrival(1.030, 2.5),  # nothing true there
    ]
    an = SimpleNamespace(t=1.0101, pose=np.array([0.0, 0.0, yaw]), arrivals=arrivals)
    rows = score_paths(truth, [an])
    assert [(r.path, r.found, r.rank) for r in rows] == [(0, True, 0), (1, True, 1), (2, False, -1)]
    assert rows[0].onset_error_ms == pytest.approx(0.1)
    assert rows[0].direction_error_deg == pytest.approx(2.0)
    assert rows[1].dt_error_ms == pytest.approx(0.1)
    assert rows[1].onset_error_ms == pytest.approx(0.2)
    s = summarize_paths(rows)
    assert s["first diffracted"]["found"] == 1
    assert s["later specular"] == pytest.approx(
        {
            "n": 2,
            "found": 1,
            "n_within_10db": 2,
            "found_within_10db": 1,
            "onset_bias_ms": 0.2,
            "onset_spread_ms": 0.0,
            "dt_error_ms": 0.1,
            "dt_rms_ms": 0.1,
            "direction_error_deg": 0.0,
            "direction_rms_deg": 0.0,
            "level_error_db": np.nan,
            "level_p90_db": np.nan,
        },
        nan_ok=True,
    )
    # an event the front end missed: every path missed
    assert not any(r.found for r in score_paths(truth, []))
    # a first detected arrival that is not the first path (20 ms late) does not find it
    late = SimpleNamespace(t=1.03, pose=np.array([0.0, 0.0, yaw]), arrivals=[arrivals[2]])
    assert not score_paths(truth, [late])[0].found


def test_the_level_difference_is_scored_against_the_paths_spectra():
    # eq. 5 as a band mean: measured 9 dB between the arrivals, true 7 dB -> error +2 dB
    from types import SimpleNamespace

    from nlosloc.bench.arrivals import score_paths

    f = np.array([0.0, 4000.0])
    paths = [
        TruePath("diffraction", 1.010, 0.5, 3.4, 1, (f, np.array([-20.0, -28.0]))),
        TruePath("reflection", 1.013, 2.0, 4.5, 1, (f, np.array([-13.0, -21.0]))),
    ]
    truth = [EventTruth(1.0, 3.0, 2.0, False, 40.0, paths)]
    arrivals = [
        _arrival(1.0101, 0.5, level_db=[-30, -31, -33]),
        _arrival(1.0131, 2.0, level_db=[-21, -22, -24]),
    ]
    an = SimpleNamespace(t=1.0101, pose=np.zeros(3), arrivals=arrivals)
    rows = score_paths(truth, [an])
    assert rows[1].level_error_db == pytest.approx(2.0)
    # without a band the true level is not known; with one it is the paths' difference
    an.band = (500.0, 2000.0)
    assert score_paths(truth, [an])[1].true_level_db == pytest.approx(7.0)


def test_a_crashing_method_is_reported_and_its_clicks_missed(monkeypatch):
    import nlosloc.localizer as loc

    real = loc.localize

    def flaky(session, cfg, **kw):
        if cfg.method == "paper":
            raise ValueError("theta_s is outside the open wedge")
        return real(session, cfg, **kw)

    monkeypatch.setattr(loc, "localize", flaky)
    r = run_case(Case("los", "los", 0, (3.0, 0.5)), methods=("physics", "paper"), doa=False)
    assert r["timing"]["paper"]["error"] == "ValueError: theta_s is outside the open wedge"
    assert {e["method"] for e in r["events"]} == {"physics"}
    s = summarize([r])["suites"]["los"]["methods"]
    assert s["paper"]["crashed_cases"] == 1
    assert s["paper"]["missed_clicks"] == 3
    assert s["physics"]["crashed_cases"] == 0
    assert s["physics"]["missed_clicks"] == 0
    assert r["arrivals"]
    assert r["arrivals"][0]["found"]


def test_a_crashing_front_end_is_reported_for_every_method(monkeypatch):
    import nlosloc.observe as obs

    def broken(*a, **kw):
        raise ValueError("poses.csv: t: time 1e+292 s is outside the pose span")

    monkeypatch.setattr(obs, "observe_session", broken)
    r = run_case(Case("los", "los", 0, (3.0, 0.5)), methods=("physics", "paper"), doa=False)
    assert {m: t["error"] for m, t in r["timing"].items()} == {
        m: "ValueError: poses.csv: t: time 1e+292 s is outside the pose span"
        for m in ("physics", "paper")
    }
    assert r["events"] == []
    assert not any(a["found"] for a in r["arrivals"])


def test_estimates_outside_the_room_are_counted():
    from nlosloc.bench.recording import Recording
    from nlosloc.bench.suites import _outside

    rec = Recording(None, [], meta={"corners": [[0, 0], [4, 0], [4, 3], [0, 3]]})
    assert [_outside(rec, x, y) for x, y in ((1, 1), (5, 1), (2, -0.5))] == [False, True, True]
    assert _outside(Recording(None, []), 9.0, 9.0) is None
    rows = _fake("rooms", "physics", [0.1, 0.2, 3.0, 4.0], [False] * 4, [10.0] * 4, 4)
    for e, out in zip(rows["events"], (False, False, True, None), strict=True):
        e["outside"] = out
    s = summarize([rows])["suites"]["rooms"]["methods"]["physics"]
    assert s["outside_fraction"] == pytest.approx(1 / 3)


def test_viewpoints_are_counted_from_the_places_the_clicks_were_heard():
    """A click 0.25 m or more from every earlier viewpoint is a new one; the summary bins the
    errors by that count (issue 13, section 7)."""
    from nlosloc.bench.suites import _viewpoints

    assert _viewpoints([[0, 0], [0.1, 0], [0.3, 0], [0.31, 0.0], [1, 1], [0.0, 0.05]]) == [
        1,
        1,
        2,
        2,
        3,
        3,
    ]
    res = [_fake("corridor", "physics", [2.0, 1.0, 0.5, 0.2, 0.1], [False] * 5, [30.0] * 5, 5)]
    for e, v in zip(res[0]["events"], [1, 1, 2, 3, 5], strict=True):
        e["viewpoints"] = v
    bins = summarize(res)["suites"]["corridor"]["methods"]["physics"]["by_viewpoints"]
    assert [b["n"] for b in bins] == [2, 1, 1, 1]
    assert [b["median_m"] for b in bins] == pytest.approx([1.5, 0.5, 0.2, 0.1])


def test_the_belief_outside_the_room_is_measured():
    """The posterior's mass on cells whose centres lie outside the outline (issue 13,
    section 3): a uniform belief on a 1 m x 1 m grid of 10 cm cells, an L-shaped outline
    holding 3/4 of it (the square less its top-right quarter) and a triangle whose
    hypotenuse passes between cell centres."""
    from nlosloc.bench.suites import _mass_outside
    from nlosloc.filter.grid import Grid
    from nlosloc.localizer import EventResult

    grid = Grid((0.05, 0.05), (10, 10), 0.1)
    ev = EventResult(0.0, "nlos", 0.0, 0.0, np.eye(2), posterior=np.full((10, 10), 0.01), grid=grid)
    ell = [[0, 0], [1, 0], [1, 0.5], [0.5, 0.5], [0.5, 1], [0, 1]]
    assert _mass_outside(ell, ev) == pytest.approx(0.25, abs=1e-12)
    # below the line y = x - 0.02 (no centre on it): the 45 cells with x > y
    tri = [[0, -0.02], [1.02, 1.0], [1.02, -0.02]]
    assert _mass_outside(tri, ev) == pytest.approx(0.55, abs=1e-12)
    assert _mass_outside(None, ev) is None
    assert _mass_outside(ell, EventResult(0.0, "nlos", 0.0, 0.0, np.eye(2))) is None
    # the summary: median and mean over the cases, after the first and the last event
    rows = [_fake("rooms", "physics", [1.0, 0.5], [False] * 2, [20.0] * 2, 2) for _ in range(3)]
    for r, (a, b) in zip(rows, ((0.6, 0.1), (0.4, 0.0), (0.2, 0.5)), strict=True):
        r["events"][0]["mass_outside"], r["events"][1]["mass_outside"] = a, b
    mo = summarize(rows)["suites"]["rooms"]["methods"]["physics"]["mass_outside"]
    assert (mo["n"], mo["first_median"], mo["last_median"]) == (3, pytest.approx(0.4), 0.1)
    assert mo["first_mean"] == pytest.approx(0.4)
    assert mo["last_mean"] == pytest.approx(0.2)
