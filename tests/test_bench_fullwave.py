"""The full-wave dev set as benchmark recordings (nlosloc.bench.fullwave).

The first part builds a tiny fake dev set (sessions written with
``write_session``, a hand-made ``scenes.json``) whose truths are known in
closed form; the second reads the real one in ``../shared/fullwave`` and is
skipped when that folder is absent.
"""

import json
import math
from pathlib import Path

import numpy as np
import pytest

from nlosloc.bench.arrivals import score_paths
from nlosloc.bench.fullwave import (
    DevSetError,
    nlos_angle_deg,
    read_recording,
    scene_edges,
    scene_faces,
    session_dirs,
)
from nlosloc.errors import NlosError, SessionError
from nlosloc.io import Session, write_session

C = 343.0
FULLWAVE = Path(__file__).resolve().parents[1].parent / "shared" / "fullwave"

# ---------------------------------------------------------------------------
# a fake dev set: one scene, a wall [0.5, 3] x [-1, 1] open to +x and a back wall at y = 3

FAKE_SCENE = {
    "walls": [
        {"name": "block", "rect": [0.5, 3.0, -1.0, 1.0], "continues_into_absorbing_layer": ["+x"]},
        {
            "name": "back",
            "rect": [-3.0, 3.0, 3.0, 3.2],
            "continues_into_absorbing_layer": ["-x", "+x"],
        },
    ]
}
EMITS = (0.1, 0.3)


def _polyline(points) -> float:
    return sum(math.dist(p, q) for p, q in zip(points, points[1:], strict=False))


def _click(t, pose, vertices, speculars=(), los=False):
    """A click entry as the dev set writes it (times t + L / c, rounded to 1 us)."""
    length = round(_polyline(vertices), 4)
    specs = []
    for point, target, face in speculars:
        ls = round(math.dist(target, point) + math.dist(point, pose[:2]), 4)
        specs.append({"length": ls, "time": round(t + ls / C, 6), "point": point, "face": face})
    return {
        "t_emit": t,
        "pose": list(pose),
        "first_arrival_path": length,
        "first_arrival_time": round(t + length / C, 6),
        "first_arrival_vertices": [list(v) for v in vertices],
        "los": los,
        "specular_paths": specs,
    }


# fake-1: centre (0, 0), target (2, 2) behind the corner (0.5, 1), reflected off y = 3 at (1.5, 3)
# fake-2: centre (1.5, 2), target (1.5, -2): around both corners of the wall's free end
# fake-3: centre (0, 0), target (0, 2) in view
FAKES = {
    "fake-1": (
        (0.0, 0.0, 0.3),
        (2.0, 2.0),
        [(2.0, 2.0), (0.5, 1.0), (0.0, 0.0)],
        [((1.5, 3.0), (2.0, 2.0), "y=3")],
    ),
    "fake-2": (
        (1.5, 2.0, -1.0),
        (1.5, -2.0),
        [(1.5, -2.0), (0.5, -1.0), (0.5, 1.0), (1.5, 2.0)],
        [],
    ),
    "fake-3": ((0.0, 0.0, 1.2), (0.0, 2.0), [(0.0, 2.0), (0.0, 0.0)], []),
}


def _session(pose, target, t_shift=0.0) -> Session:
    rng = np.random.default_rng(0)
    angles = np.arange(8) * np.pi / 4
    array = np.column_stack([0.1 * np.cos(angles), 0.1 * np.sin(angles), np.zeros(8)])
    return Session(
        audio=(1e-3 * rng.standard_normal((8000, 8))).astype(np.float32),
        sample_rate=16000.0,
        start_time=0.0,
        array=array,
        poses=np.array([[0.0, *pose], [0.5, *pose]]),
        p_detect=0.9,
        speed_of_sound=C,
        truth=np.array([[t + t_shift, *target] for t in EMITS]),
    )


def _entry(name, pose, target, vertices, speculars):
    clicks = [_click(t, pose, vertices, speculars, los=len(vertices) == 2) for t in EMITS]
    return {
        "name": name,
        "scene": "fake",
        "note": "a fake session",
        "target": list(target),
        "motion": "static",
        "n_clicks": len(clicks),
        "noise_std": 1e-3,
        "snr_db": 30.0,
        "snr_db_per_click": [30.0, 30.0],
        "nlos": len(vertices) > 2,
        "clicks": clicks,
    }


@pytest.fixture(scope="module")
def fake(tmp_path_factory) -> Path:
    """A dev-set root: sessions/fake-{1,2,3} and scenes.json."""
    root = tmp_path_factory.mktemp("devset")
    entries = []
    for name, (pose, target, vertices, speculars) in FAKES.items():
        write_session(_session(pose, target), root / "sessions" / name)
        entries.append(_entry(name, pose, target, vertices, speculars))
    scenes = {"format": "nlosloc-devset/1", "scenes": {"fake": FAKE_SCENE}, "sessions": entries}
    (root / "scenes.json").write_text(json.dumps(scenes))
    return root


def _scenes(root: Path) -> dict:
    return json.loads((root / "scenes.json").read_text())


def _copy_with(tmp_path: Path, fake: Path, edit) -> Path:
    """The fake fake-1 session beside an edited scenes.json, in tmp_path."""
    scenes = _scenes(fake)
    edit(scenes)
    pose, target, *_ = FAKES["fake-1"]
    write_session(_session(pose, target), tmp_path / "sessions" / "fake-1")
    (tmp_path / "scenes.json").write_text(json.dumps(scenes))
    return tmp_path / "sessions" / "fake-1"


def test_session_dirs_accepts_root_folder_and_session(fake):
    names = ["fake-1", "fake-2", "fake-3"]
    assert [p.name for p in session_dirs(fake)] == names
    assert [p.name for p in session_dirs(fake / "sessions")] == names
    assert session_dirs(fake / "sessions" / "fake-2") == [fake / "sessions" / "fake-2"]


def test_session_dirs_names_an_empty_folder(tmp_path):
    (tmp_path / "notes").mkdir()
    with pytest.raises(NlosError, match=f"^{tmp_path}: no session folder"):
        session_dirs(tmp_path)
    with pytest.raises(NlosError, match="no session folder"):
        session_dirs(tmp_path / "absent")


def test_one_vertex_path_and_specular_exactly(fake):
    rec = read_recording(fake / "sessions" / "fake-1")
    assert len(rec.truths) == 2
    for tr, t in zip(rec.truths, EMITS, strict=True):
        assert (tr.t, tr.x, tr.y, tr.los) == (t, 2.0, 2.0, False)
        first, refl = tr.paths
        length = math.hypot(1.5, 1.0) + math.hypot(0.5, 1.0)
        assert first.kind == "diffraction"
        assert first.family == "diffracted"
        assert first.order == 1
        assert first.length == round(length, 4)
        assert first.time == round(t + round(length, 4) / C, 6)
        assert first.azimuth == pytest.approx(math.atan2(1.0, 0.5), abs=1e-12)
        # the turn at (0.5, 1): from 63.43 deg (centre -> corner) to 33.69 deg (corner -> target)
        turn = math.degrees(math.atan2(1.0, 0.5) - math.atan2(1.0, 1.5))
        assert tr.nlos_angle_deg == pytest.approx(turn, abs=1e-9)
        assert (refl.kind, refl.order, refl.family) == ("reflection", 1, "specular")
        assert refl.length == round(math.sqrt(20.0), 4)
        assert refl.time == round(t + round(math.sqrt(20.0), 4) / C, 6)
        assert refl.azimuth == pytest.approx(math.atan2(3.0, 1.5), abs=1e-12)


def test_two_vertex_path_sums_both_turns(fake):
    rec = read_recording(fake / "sessions" / "fake-2")
    (first,) = rec.truths[0].paths
    assert (first.kind, first.order) == ("diffraction-diffraction", 2)
    assert first.length == round(2.0 + 2.0 * math.sqrt(2.0), 4)
    assert first.azimuth == pytest.approx(-0.75 * math.pi, abs=1e-12)
    assert rec.truths[0].nlos_angle_deg == pytest.approx(90.0, abs=1e-9)


def test_in_view_angle_is_minus_the_nearest_edge_turn(fake):
    rec = read_recording(fake / "sessions" / "fake-3")
    tr = rec.truths[1]
    assert tr.los
    (direct,) = tr.paths
    assert (direct.kind, direct.order, direct.length) == ("direct", 0, 2.0)
    assert direct.azimuth == pytest.approx(math.pi / 2, abs=1e-12)
    # the shortest diffraction is over (0.5, 1): 63.43 deg to 116.57 deg
    turn = math.degrees(math.atan2(1.0, -0.5) - math.atan2(1.0, 0.5))
    assert tr.nlos_angle_deg == pytest.approx(-turn, abs=1e-9)


def test_nlos_angle_in_view_edge_cases():
    a, b = scene_faces(FAKE_SCENE)
    line = np.array([[0.0, 2.0], [0.0, 0.0]])
    # an edge turning the path by more than 90 degrees says nothing
    assert math.isnan(nlos_angle_deg(line, True, np.array([[0.0, -1.0]]), (a, b)))
    assert math.isnan(nlos_angle_deg(line, True, np.empty((0, 2)), (a, b)))
    # an edge hidden behind the wall from the target does not count
    hidden = np.array([[-1.0, 0.0], [0.0, 0.0]])
    assert math.isnan(nlos_angle_deg(hidden, True, np.array([[3.0, 0.0]]), (a, b)))


def test_scene_edges_are_the_free_corners():
    edges = scene_edges(FAKE_SCENE)
    np.testing.assert_array_equal(edges, [[0.5, -1.0], [0.5, 1.0]])
    a, b = scene_faces(FAKE_SCENE)
    assert a.shape == b.shape == (8, 2)


def test_meta_reports_scene_noise_and_time_convention(fake):
    meta = read_recording(fake / "sessions" / "fake-1").meta
    assert meta["session"] == "fake-1"
    assert meta["scene"] == "fake"
    assert meta["motion"] == "static"
    assert meta["note"] == "a fake session"
    assert (meta["noise_std"], meta["snr_db"], meta["snr_db_per_click"]) == (
        1e-3,
        30.0,
        [30.0, 30.0],
    )
    assert "peak" in meta["time_reference"]
    assert meta["truth_source"].endswith("scenes.json")


def test_score_paths_takes_the_truths(fake):
    rec = read_recording(fake / "sessions" / "fake-1")
    rows = score_paths(rec.truths, [])
    assert [(r.click, r.path, r.kind, r.found) for r in rows] == [
        (0, 0, "diffraction", False),
        (0, 1, "reflection", False),
        (1, 0, "diffraction", False),
        (1, 1, "reflection", False),
    ]


def test_without_scenes_json_falls_back_to_truth_csv(tmp_path):
    pose, target, *_ = FAKES["fake-1"]
    folder = write_session(_session(pose, target), tmp_path / "alone")
    rec = read_recording(folder)
    assert [(t.t, t.x, t.y, t.los, t.paths) for t in rec.truths] == [
        (0.1, 2.0, 2.0, False, []),
        (0.3, 2.0, 2.0, False, []),
    ]
    assert all(math.isnan(t.nlos_angle_deg) for t in rec.truths)
    assert "no scenes.json" in rec.meta["truth_source"]
    assert "placeholders" in rec.meta["truth_source"]


def test_unlisted_session_falls_back_to_truth_csv(tmp_path, fake):
    def drop(scenes):
        scenes["sessions"] = [e for e in scenes["sessions"] if e["name"] != "fake-1"]

    rec = read_recording(_copy_with(tmp_path, fake, drop))
    assert [t.paths for t in rec.truths] == [[], []]
    assert "does not list the session" in rec.meta["truth_source"]


def test_explicit_scenes_json_is_used(tmp_path, fake):
    pose, target, *_ = FAKES["fake-1"]
    folder = write_session(_session(pose, target), tmp_path / "fake-1")
    rec = read_recording(folder, fake / "scenes.json")
    assert len(rec.truths[0].paths) == 2


def test_no_truth_at_all_is_an_error(tmp_path):
    pose, target, *_ = FAKES["fake-1"]
    s = _session(pose, target)
    s.truth = None
    folder = write_session(s, tmp_path / "blind")
    with pytest.raises(NlosError, match="truth.csv: missing"):
        read_recording(folder)


def test_scenes_json_not_matching_truth_csv_is_an_error(tmp_path, fake):
    def shift(scenes):
        scenes["sessions"][0]["clicks"][1]["t_emit"] += 1e-3

    with pytest.raises(DevSetError, match=r"click 1 .* is not line 3 of .*truth.csv"):
        read_recording(_copy_with(tmp_path, fake, shift))


def test_times_off_the_session_clock_are_an_error(tmp_path, fake):
    def late(scenes):
        scenes["sessions"][0]["clicks"][0]["first_arrival_time"] += 1e-3

    with pytest.raises(DevSetError, match=r"first_arrival_time: .*expected t_emit \+ length / c"):
        read_recording(_copy_with(tmp_path, fake, late))


def test_missing_key_names_the_file_and_key(tmp_path, fake):
    def drop_key(scenes):
        del scenes["sessions"][0]["clicks"][0]["first_arrival_vertices"]

    with pytest.raises(DevSetError, match=r"scenes.json: fake-1: clicks\[0\]: missing key"):
        read_recording(_copy_with(tmp_path, fake, drop_key))


def test_malformed_scenes_json_names_it(tmp_path, fake):
    folder = _copy_with(tmp_path, fake, lambda s: None)
    (tmp_path / "scenes.json").write_text("{not json")
    with pytest.raises(DevSetError, match=r"scenes.json: malformed JSON"):
        read_recording(folder)


def test_malformed_session_names_the_file(tmp_path, fake):
    folder = _copy_with(tmp_path, fake, lambda s: None)
    (folder / "session.toml").write_text("format = [")
    with pytest.raises(SessionError, match=r"session.toml: malformed TOML"):
        read_recording(folder)


def test_a_sessions_subfolder_without_manifest_is_listed_and_fails(tmp_path, fake):
    _copy_with(tmp_path, fake, lambda s: None)
    (tmp_path / "sessions" / "broken").mkdir()
    dirs = session_dirs(tmp_path)
    assert [p.name for p in dirs] == ["broken", "fake-1"]
    with pytest.raises(SessionError, match=r"broken/session.toml: missing session manifest"):
        read_recording(dirs[0])


# ---------------------------------------------------------------------------
# the real dev set

needs_data = pytest.mark.skipif(
    not (FULLWAVE / "scenes.json").is_file(), reason=f"the full-wave dev set is not at {FULLWAVE}"
)


@pytest.fixture(scope="module")
def devset():
    """``{name: (recording, scenes.json entry)}`` of the 14 sessions."""
    scenes = json.loads((FULLWAVE / "scenes.json").read_text())
    entries = {e["name"]: e for e in scenes["sessions"]}
    return {d.name: (read_recording(d), entries[d.name]) for d in session_dirs(FULLWAVE)}


@needs_data
def test_every_session_reads_with_one_truth_per_click(devset):
    assert len(devset) == 14
    # 12 static sessions of 3 clicks, 2 walked of 4 (the README says 45 sound events: 44)
    assert sum(len(rec.truths) for rec, _ in devset.values()) == 44
    for rec, entry in devset.values():
        assert len(rec.truths) == entry["n_clicks"] == len(entry["clicks"])
        assert rec.meta["scene"] == entry["scene"]
        assert rec.session.speed_of_sound == C


@needs_data
def test_path_times_are_emission_plus_length_over_c(devset):
    for rec, entry in devset.values():
        c = rec.session.speed_of_sound
        for tr, click in zip(rec.truths, entry["clicks"], strict=True):
            assert tr.t == click["t_emit"]
            first = tr.paths[0]
            assert first.time == click["first_arrival_time"]
            assert abs(first.time - (tr.t + first.length / c)) < 1e-6
            for p in tr.paths[1:]:
                assert abs(p.time - (tr.t + p.length / c)) < 1e-6


@needs_data
def test_lengths_match_the_geometry(devset):
    for _, entry in devset.values():
        for click in entry["clicks"]:
            centre = click["pose"][:2]
            vertices = [*click["first_arrival_vertices"][:-1], centre]
            assert abs(_polyline(vertices) - click["first_arrival_path"]) < 1e-4
            for sp in click["specular_paths"]:
                legs = math.dist(entry["target"], sp["point"]) + math.dist(sp["point"], centre)
                assert abs(legs - sp["length"]) < 2e-4


@needs_data
def test_azimuths_match_the_geometry(devset):
    for rec, entry in devset.values():
        for tr, click in zip(rec.truths, entry["clicks"], strict=True):
            x, y = click["pose"][:2]
            # the solver's ring is where the session's pose puts it at the emission
            np.testing.assert_allclose(rec.session.pose_at(tr.t), click["pose"], atol=1e-5)
            vx, vy = click["first_arrival_vertices"][-2]
            assert abs(tr.paths[0].azimuth - math.atan2(vy - y, vx - x)) < 1e-9
            specs = sorted(click["specular_paths"], key=lambda s: s["time"])
            for p, sp in zip(tr.paths[1:], specs, strict=True):
                px, py = sp["point"]
                assert abs(p.azimuth - math.atan2(py - y, px - x)) < 1e-9


@needs_data
def test_two_corner_and_in_view_sessions(devset):
    two = {n for n, (rec, _) in devset.items() if rec.truths[0].paths[0].order == 2}
    assert two == {"doorway-3", "thick-2", "thick-4"}
    for name in ("thick-2", "thick-4"):
        for tr in devset[name][0].truths:
            assert tr.paths[0].kind == "diffraction-diffraction"
            assert tr.nlos_angle_deg > 60.0
    for name, (rec, _) in devset.items():
        assert all(tr.los == (name == "pillar-2") for tr in rec.truths)
    for tr in devset["pillar-2"][0].truths:
        assert tr.paths[0].kind == "direct"
        # in view: the pillar's corner (0, 1) turns the path by 9.8 degrees
        assert tr.nlos_angle_deg == pytest.approx(-9.82, abs=0.01)


@needs_data
def test_truth_time_is_the_wavelet_peak(devset):
    """In view, every channel peaks within 2 samples of t + |target - mic| / c."""
    rec, _ = devset["pillar-2"]
    s = rec.session
    for tr in rec.truths:
        x, y, yaw = s.pose_at(tr.t)
        rot = np.array([[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]])
        mics = np.array([x, y]) + s.array[:, :2] @ rot.T
        for m, mic in enumerate(mics):
            t_peak = tr.t + math.dist((tr.x, tr.y), mic) / s.speed_of_sound
            n = int(round((t_peak - s.start_time) * s.sample_rate))
            k = n - 48 + int(np.argmax(s.audio[n - 48 : n + 48, m]))
            assert abs(k - n) <= 2


def test_bench_cli_runs_the_suite_on_a_folder_and_skips_without_one(fake, tmp_path, capsys):
    from nlosloc.cli import main

    out = tmp_path / "b.json"
    args = ["bench", "--only", "suites", "--suites", "fullwave", "--json", str(out)]
    assert main([*args, "--data", str(fake)]) == 0
    res = json.loads(out.read_text())["suites"]
    assert res["skipped"] == []
    assert len(res["results"]) == len(session_dirs(fake))
    assert res["summary"]["suites"]["fullwave"]["methods"]["physics"]["clicks"] == sum(
        r["clicks"] for r in res["results"]
    )
    for data in ([], ["--data", str(tmp_path / "absent")]):
        assert main([*args, *data]) == 0
        assert "fullwave: skipped" in capsys.readouterr().out
        assert json.loads(out.read_text())["suites"]["results"] == []


def test_bench_cli_bad_data_folders_are_one_line_errors(tmp_path, capsys):
    from nlosloc.cli import main

    (tmp_path / "empty").mkdir()
    (tmp_path / "broken" / "s1").mkdir(parents=True)
    (tmp_path / "broken" / "s1" / "session.toml").write_text("x\n")
    args = ["bench", "--only", "suites", "--suites", "fullwave", "--data"]
    assert main([*args, str(tmp_path / "empty")]) == 2
    assert main([*args, str(tmp_path / "broken")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2
    assert str(tmp_path / "empty") in err[0]
    assert err[1].startswith("nlosloc: error: bench case fullwave:")
    assert "s1/session.toml: malformed TOML" in err[1]
