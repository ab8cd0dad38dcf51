"""Session files (``nlosloc-session/1``): exact round trip, conformance to the spec, reader errors.

The malformed sessions are committed under ``tests/fixtures/sessions/`` (written by
``tests/fixtures/make_fixtures.py`` from a tiny valid session, one corruption each).
"""

from __future__ import annotations

import importlib.util
import json
import math
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
import soundfile as sf

from nlosloc._toml import tomllib
from nlosloc.errors import SessionError
from nlosloc.io import SESSION_FORMAT, ReadLimits, Scan, Session, read_session, write_session
from nlosloc.io.files import OutputError
from nlosloc.sim.scene import load_scene
from nlosloc.sim.simulate import simulate

FIXTURES = Path(__file__).parent / "fixtures"
SESSIONS = FIXTURES / "sessions"


def _load_make_fixtures():
    spec = importlib.util.spec_from_file_location("make_fixtures", FIXTURES / "make_fixtures.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


make_fixtures = _load_make_fixtures()


def assert_sessions_equal(got: Session, want: Session):
    """Everything the format carries is read back exactly."""
    assert got.audio.dtype == np.float32
    np.testing.assert_array_equal(got.audio, np.asarray(want.audio, dtype=np.float32))
    assert got.sample_rate == want.sample_rate
    assert got.start_time == want.start_time
    np.testing.assert_array_equal(got.array, want.array)
    np.testing.assert_array_equal(got.poses, want.poses)
    assert got.speed_of_sound == want.speed_of_sound
    assert got.max_range == want.max_range
    assert got.p_detect == want.p_detect
    if want.truth is None:
        assert got.truth is None
    else:
        np.testing.assert_array_equal(got.truth, want.truth)
    assert len(got.scans) == len(want.scans)
    for i, (a, b) in enumerate(zip(got.scans, want.scans, strict=True)):
        assert a.t == b.t, i
        assert a.angle_min == b.angle_min, i
        assert a.angle_increment == b.angle_increment, i
        np.testing.assert_array_equal(a.ranges, b.ranges, err_msg=f"scan {i}")  # NaN == NaN
        if b.detections is None:
            assert a.detections is None, i
        else:
            np.testing.assert_array_equal(a.detections, np.reshape(b.detections, (-1, 2)))


@pytest.fixture(scope="module", params=["los", "chamber:5"])
def simulated(request, tmp_path_factory):
    """A simulated session and the folder it was written to."""
    sim = simulate(load_scene(request.param))
    folder = tmp_path_factory.mktemp(request.param.replace(":", "-"))
    write_session(sim.session, folder)
    return sim.session, folder


# ---------------------------------------------------------------------------
# round trip


def test_round_trip_simulated(simulated):
    session, folder = simulated
    back = read_session(folder)
    assert_sessions_equal(back, session)
    assert back.audio.shape == (96000, 8)
    assert back.meta["generator"]["name"] == "nlosloc"
    assert back.meta["generator"]["scene"] in ("los", "chamber")


def test_round_trip_is_stable(simulated, tmp_path):
    # read -> write -> read gives the same session and the same text files
    _, folder = simulated
    first = read_session(folder)
    write_session(first, tmp_path)
    assert_sessions_equal(read_session(tmp_path), first)
    for name in ("session.toml", "poses.csv", "scans.jsonl", "truth.csv"):
        assert (tmp_path / name).read_text() == (folder / name).read_text(), name


def test_round_trip_edge_values(tmp_path):
    # awkward floats, scans without a verdict, empty detections, no truth, unicode meta
    rng = np.random.default_rng(0)
    audio = rng.normal(0, 1, (333, 3)).astype(np.float32)
    audio[0] = [np.float32(1e-38), np.float32(-0.0), np.float32(3.4e38)]
    session = Session(
        audio=audio,
        sample_rate=22050.0,
        start_time=12.345678901234567,
        array=np.array([[0.1, 0.0, 1.0], [1 / 3, -2 / 3, 1e-17], [-0.1, 0.2, 0.95]]),
        poses=np.array([[0.1, 1 / 7, -1e300, np.pi], [0.1 + 1e-15, 2.0, 3.0, -np.pi / 3]]),
        scans=[
            Scan(0.1, -np.pi / 4, np.pi / 360, np.array([np.nan, 1 / 3, 0.0]), None),
            Scan(0.2, -np.pi / 4, np.pi / 360, np.array([]), np.zeros((0, 2))),
            Scan(0.3, 0.0, 0.1, np.array([np.nan]), np.array([[1 / 3, -2 / 3], [5e-324, 7.0]])),
        ],
        max_range=4.5,
        p_detect=None,
        speed_of_sound=340.29,
        truth=None,
        meta={"generator": {"scene": 'caf\u00e9 "\u2603" \U0001f600 \\ tab\t'}},
    )
    write_session(session, tmp_path)
    assert not (tmp_path / "truth.csv").exists()
    # beyond what the reader accepts by default (0.015 s, a 3.4e38 sample, y = -1e300)
    with pytest.raises(SessionError, match="too short"):
        read_session(tmp_path)
    anything = ReadLimits(min_duration=0.0, max_sample=math.inf, extent=math.inf)
    back = read_session(tmp_path, anything, remove_dc=False)
    assert_sessions_equal(back, session)
    assert back.meta["generator"]["scene"] == session.meta["generator"]["scene"]
    assert "p_detect" not in tomllib.loads((tmp_path / "session.toml").read_text())["camera"]


def test_write_replaces_a_session_whole_and_only_when_forced(tmp_path, simulated):
    session, _ = simulated
    write_session(session, tmp_path)
    assert (tmp_path / "truth.csv").exists()
    (tmp_path / "result.json").write_text("{}")  # a stale result beside the session
    no_truth = Session(**{**session.__dict__, "truth": None})
    with pytest.raises(OutputError, match="not empty .*--force"):
        write_session(no_truth, tmp_path)
    assert (tmp_path / "truth.csv").exists()  # refused: nothing touched
    write_session(no_truth, tmp_path, force=True)
    assert not (tmp_path / "truth.csv").exists()
    assert not (tmp_path / "result.json").exists()
    assert read_session(tmp_path).truth is None
    assert [p.name for p in tmp_path.parent.iterdir() if ".partial-" in p.name] == []
    other = tmp_path.with_name(tmp_path.name + "-other")
    other.mkdir()
    (other / "notes.txt").write_text("mine")
    with pytest.raises(OutputError, match="not a session folder"):
        write_session(no_truth, other, force=True)
    assert (other / "notes.txt").read_text() == "mine"


# ---------------------------------------------------------------------------
# conformance of the written files to docs/session-format.md


def test_manifest(simulated):
    session, folder = simulated
    data = tomllib.loads((folder / "session.toml").read_text())
    assert data["format"] == "nlosloc-session/1" == SESSION_FORMAT
    assert data["audio"]["file"] == "audio.wav"
    assert data["audio"]["start_time"] == 0.0
    assert np.array_equal(data["array"]["positions"], session.array)
    assert data["camera"]["max_range"] == session.max_range
    assert data["camera"]["p_detect"] == session.p_detect
    assert data["environment"]["speed_of_sound"] == session.speed_of_sound


def test_audio_file(simulated):
    session, folder = simulated
    info = sf.info(str(folder / "audio.wav"))
    assert info.format == "WAV"
    assert info.channels == len(session.array)
    assert info.samplerate == session.sample_rate
    assert info.frames == len(session.audio)


def test_poses_csv(simulated):
    session, folder = simulated
    lines = (folder / "poses.csv").read_text().splitlines()
    assert lines[0] == "t,x,y,yaw"
    assert len(lines) == 1 + len(session.poses)
    t = [float(ln.split(",")[0]) for ln in lines[1:]]
    assert all(b > a for a, b in zip(t, t[1:], strict=False))
    assert all(len(ln.split(",")) == 4 for ln in lines[1:])


def test_scans_jsonl(simulated):
    session, folder = simulated
    text = (folder / "scans.jsonl").read_text()
    assert "NaN" not in text
    assert "Infinity" not in text
    lines = text.splitlines()
    assert len(lines) == len(session.scans)
    n_null = 0
    for line, scan in zip(lines, session.scans, strict=True):
        obj = json.loads(line)
        assert set(obj) == {"t", "angle_min", "angle_increment", "ranges", "detections"}
        assert len(obj["ranges"]) == len(scan.ranges)
        for r, want in zip(obj["ranges"], scan.ranges, strict=True):
            if math.isnan(want):
                assert r is None
                n_null += 1
            else:
                assert isinstance(r, float)
                assert r == want
        for d in obj["detections"]:
            assert set(d) == {"x", "y"}
    assert n_null > 0  # beams with no return within max_range are null


def test_truth_csv(simulated):
    session, folder = simulated
    lines = (folder / "truth.csv").read_text().splitlines()
    assert lines[0] == "t,x,y"
    assert len(lines) == 1 + len(session.truth)


# ---------------------------------------------------------------------------
# reader validation: committed fixtures, one corruption each

# fixture folder -> (file the message must name, what it must say)
BAD_SESSIONS = {
    "wrong_channel_count": ("audio.wav", r"expected 4 channels .*, got 3"),
    "nan_audio": ("audio.wav", r"NaN or inf sample \(first at sample 100\)"),
    "missing_audio": ("audio.wav", r"missing audio file"),
    "poses_not_increasing": ("poses.csv", r"line 4: times must increase"),
    "poses_nan": ("poses.csv", r"line 3: NaN or inf value"),
    "poses_bad_header": ("poses.csv", r"expected header t,x,y,yaw"),
    "poses_not_utf8": ("poses.csv", r"not a UTF-8 text file"),
    "missing_poses": ("poses.csv", r"missing poses file"),
    "malformed_json": ("scans.jsonl", r"line 2: malformed JSON"),
    "scan_missing_ranges": ("scans.jsonl", r"line 2: missing required key 'ranges'"),
    "missing_max_range": ("session.toml", r"missing required key camera\.max_range"),
    "missing_audio_file_key": ("session.toml", r"missing required key audio\.file"),
    "wrong_format": (
        "session.toml",
        r"format: expected 'nlosloc-session/1' or 'nlosloc-session/2', got 'nlosloc-session/9'",
    ),
    "array_collinear": ("session.toml", r"array\.positions: the microphones are collinear"),
}


@pytest.mark.parametrize("case", sorted(BAD_SESSIONS))
def test_bad_session_fixture(case):
    file, what = BAD_SESSIONS[case]
    folder = SESSIONS / case
    assert folder.is_dir(), f"run tests/fixtures/make_fixtures.py: {folder} is missing"
    with pytest.raises(SessionError, match=f"^{re.escape(str(folder / file))}: {what}") as err:
        read_session(folder)
    assert "\n" not in str(err.value)


def test_valid_fixture_reads():
    session = read_session(SESSIONS / "valid")
    assert session.audio.shape == (800, 3)
    assert session.sample_rate == 8000
    assert len(session.poses) == 4
    assert [s.detections is None for s in session.scans] == [False, False, True]
    assert_sessions_equal(session, make_fixtures.tiny_session())


def test_fixture_folders_match_the_script():
    committed = {p.name for p in SESSIONS.iterdir() if p.is_dir()}
    assert committed == {"valid", *make_fixtures.CORRUPTIONS}
    assert set(make_fixtures.CORRUPTIONS) == set(BAD_SESSIONS)
    for folder in SESSIONS.iterdir():
        size = sum(f.stat().st_size for f in folder.iterdir())
        assert size < 20_000, folder


def _drop_version(path: Path) -> bytes:
    return b"".join(
        ln for ln in path.read_bytes().splitlines(True) if not ln.startswith(b"version")
    )


def test_fixture_script_reproduces_the_errors(tmp_path):
    # the script still works, and what it writes fails the same way
    names = make_fixtures.make_all(tmp_path)
    assert sorted(names) == sorted(["valid", *BAD_SESSIONS])
    read_session(tmp_path / "valid")
    for case, (file, what) in BAD_SESSIONS.items():
        with pytest.raises(
            SessionError, match=f"^{re.escape(str(tmp_path / case / file))}: {what}"
        ):
            read_session(tmp_path / case)
        for name in ("session.toml", "poses.csv", "scans.jsonl", "truth.csv"):
            a, b = tmp_path / case / name, SESSIONS / case / name
            assert a.exists() == b.exists(), (case, name)
            if a.exists():
                # (the generator line carries the package version)
                assert _drop_version(a) == _drop_version(b), (case, name)


# ---------------------------------------------------------------------------
# reader validation: further cases built on the valid fixture


def _copy_valid(tmp_path) -> Path:
    folder = tmp_path / "s"
    shutil.copytree(SESSIONS / "valid", folder)
    return folder


def _edit(path: Path, old: str, new: str):
    text = path.read_text()
    assert old in text
    path.write_text(text.replace(old, new, 1))


@pytest.mark.parametrize(
    ("file", "old", "new", "what"),
    [
        pytest.param(
            "session.toml",
            'file = "audio.wav"',
            "file = 5",
            r"audio\.file: expected a file name",
            id="audio-file-not-string",
        ),
        pytest.param(
            "session.toml",
            "max_range = 6.0",
            "max_range = 0.0",
            r"camera\.max_range: expected a number in \(0, 100\]",
            id="max-range-zero",
        ),
        pytest.param(
            "session.toml",
            "p_detect = 0.9",
            "p_detect = 1.5",
            r"camera\.p_detect: expected a number in \[0, 1\]",
            id="p-detect-above-1",
        ),
        pytest.param(
            "session.toml", "[audio]", "[audio\n", r"malformed TOML", id="manifest-bad-toml"
        ),
        pytest.param(
            "session.toml",
            'format = "nlosloc-session/1"\n',
            "",
            r"missing required key format",
            id="no-format-key",
        ),
        pytest.param(
            "session.toml",
            "positions = [",
            'positions = ["a", ',
            r"array\.positions: expected",
            id="positions-not-numbers",
        ),
        pytest.param(
            "scans.jsonl",
            '"t": 0.025',
            '"t": 0.0',
            r"line 2: t must increase",
            id="scan-t-repeated",
        ),
        pytest.param(
            "scans.jsonl",
            '"t": 0.025',
            '"t": NaN',
            r"line 2: t: expected a finite number",
            id="scan-t-nan",
        ),
        pytest.param(
            "scans.jsonl",
            '"ranges": [2.0',
            '"ranges": [-2.0',
            r"line 1: ranges\[0\]: expected a number in \[0, 100\]",
            id="negative-range",
        ),
        pytest.param(
            "scans.jsonl",
            '"ranges": [2.0',
            '"ranges": ["far"',
            r"line 1: ranges: expected a list",
            id="string-range",
        ),
        pytest.param(
            "scans.jsonl",
            '{"x": 1.5',
            '{"x": "1.5"',
            r"line 1: detections\[0\]\.x: expected a finite number, got '1\.5'",
            id="detection-x-string",
        ),
        pytest.param(
            "scans.jsonl",
            '{"x": 1.5',
            '{"x": true',
            r"line 1: detections\[0\]\.x: expected a finite number, got True",
            id="detection-x-bool",
        ),
        pytest.param(
            "scans.jsonl",
            '"detections": []',
            '"detections": 3',
            r"line 2: detections: expected a",
            id="detections-not-list",
        ),
        pytest.param(
            "poses.csv", "0.02,0.01", "0.02,east", r"line 3: expected numbers", id="pose-not-number"
        ),
        pytest.param(
            "poses.csv",
            "0.02,0.01,0.0,0.05",
            "0.02,0.01,0.0",
            r"line 3: expected 4 values, got 3",
            id="pose-short-row",
        ),
    ],
)
def test_bad_session_edit(tmp_path, file, old, new, what):
    folder = _copy_valid(tmp_path)
    _edit(folder / file, old, new)
    with pytest.raises(SessionError, match=f"^{re.escape(str(folder / file))}: {what}") as err:
        read_session(folder)
    assert "\n" not in str(err.value)


def test_scans_not_utf8(tmp_path):
    folder = _copy_valid(tmp_path)
    (folder / "scans.jsonl").write_bytes(b'{"t": 0.0, \xff}\n')
    with pytest.raises(SessionError, match=re.escape(f"{folder / 'scans.jsonl'}: not a UTF-8")):
        read_session(folder)


def test_no_session_folder(tmp_path):
    with pytest.raises(SessionError, match=re.escape(f"{tmp_path / 'nope'}: no such session")):
        read_session(tmp_path / "nope")
    with pytest.raises(SessionError, match=re.escape(f"{tmp_path / 'session.toml'}: missing")):
        read_session(tmp_path)


def test_optional_files_may_be_absent(tmp_path):
    folder = _copy_valid(tmp_path)
    (folder / "scans.jsonl").unlink()
    (folder / "truth.csv").unlink()
    session = read_session(folder)
    assert session.scans == []
    assert session.truth is None
