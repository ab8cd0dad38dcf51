"""Reliability (issue 15): nothing lost, nothing silently wrong, bounded on any input.

Each hostile or careless input of the issue has a regression case here, run
through the CLI in-process (``nlosloc.cli.main``): exit 0 with a valid result,
or exit 2 with one line that names a file. A fuzz test mutates every file of a
tiny valid session and asserts the same of whatever comes out, plus: no
traceback, no hang, no NaN in a result, no write outside ``--out``.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import os
import shutil
import signal
from pathlib import Path

import numpy as np
import pytest
import soundfile as sf
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from nlosloc.cli import main
from nlosloc.evaluate import read_result
from nlosloc.io import read_session, write_session
from simcache import simulated_copy

VALID = Path(__file__).parent / "fixtures" / "sessions" / "valid"
FILES = ("session.toml", "audio.wav", "poses.csv", "scans.jsonl", "truth.csv")


def run_cli(argv: list[str], timeout: int = 60) -> tuple[int, str, str]:
    """``main(argv)`` with its exit status, stdout and stderr; a hang past ``timeout`` s fails."""

    def hang(*_):
        raise TimeoutError(f"nlosloc {' '.join(argv)} ran past {timeout} s")

    out, err = io.StringIO(), io.StringIO()
    old = signal.signal(signal.SIGALRM, hang)
    signal.alarm(timeout)
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            rc = main(argv)
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)
    return rc, out.getvalue(), err.getvalue()


def assert_clean_outcome(rc: int, err: str, out_file: Path, names: str) -> None:
    """Exit 0 and a valid, NaN-free result; or exit 2 and one error line naming ``names``."""
    assert rc in (0, 2), (rc, err)
    errors = [ln for ln in err.splitlines() if ln.startswith("nlosloc: error:")]
    if rc == 2:
        assert len(errors) == 1, err
        assert names in errors[0] or "--" in errors[0], errors[0]
        return
    assert errors == [], err
    text = out_file.read_text()
    json.loads(text, parse_constant=lambda c: pytest.fail(f"{c} in {out_file}"))
    read_result(out_file)


def _copy(tmp_path: Path, src: Path = VALID) -> Path:
    d = tmp_path / "s"
    shutil.copytree(src, d)
    return d


def _edit(path: Path, old: str, new: str) -> None:
    text = path.read_text()
    assert old in text, (path, old)
    path.write_text(text.replace(old, new, 1))


# ---------------------------------------------------------------------------
# nothing lost


def test_localize_refuses_to_overwrite_its_input(tmp_path):
    s = _copy(tmp_path)
    before = {n: (s / n).read_bytes() for n in FILES}
    for target in ("session.toml", "audio.wav", "poses.csv", "scans.jsonl", "truth.csv"):
        rc, _, err = run_cli(["localize", str(s), "--out", str(s / "." / target)])
        assert rc == 2
        assert err.strip() == (
            f"nlosloc: error: {s / '.' / target}: is an input of this command; "
            "refusing to overwrite it"
        )
    rc, _, err = run_cli(["localize", str(s), "--out", str(tmp_path / "r.json"), "--belief",
                          str(s / "poses.csv")])  # fmt: skip
    assert rc == 2
    assert "poses.csv: is an input" in err
    assert {n: (s / n).read_bytes() for n in FILES} == before
    assert not (tmp_path / "r.json").exists()  # refused before any work


def test_simulate_needs_force_and_replaces_the_whole_folder(tmp_path):
    out = tmp_path / "s"
    assert run_cli(["simulate", "los", "--out", str(out)])[0] == 0
    stale = out / "result.json"
    stale.write_text("{}")
    rc, _, err = run_cli(["simulate", "los", "--out", str(out)])
    assert rc == 2
    assert err.strip() == f"nlosloc: error: {out}: folder is not empty (use --force to replace it)"
    assert stale.exists()
    assert run_cli(["simulate", "los", "--out", str(out), "--force"])[0] == 0
    assert not stale.exists()  # the old session went whole, its stale result with it
    read_session(out)
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("keep")
    rc, _, err = run_cli(["simulate", "los", "--out", str(mine), "--force"])
    assert rc == 2
    assert "is not a session folder" in err
    assert (mine / "notes.txt").read_text() == "keep"
    assert not any(p.name.startswith(".") for p in tmp_path.iterdir())  # no partial folder


def test_interrupted_session_write_leaves_nothing(tmp_path, monkeypatch):
    import nlosloc.io.write as writer

    session = read_session(VALID)

    def interrupt(*_a, **_k):
        raise KeyboardInterrupt

    monkeypatch.setattr(writer.sf, "write", interrupt)
    with pytest.raises(KeyboardInterrupt):
        write_session(session, tmp_path / "s")
    assert list(tmp_path.iterdir()) == []  # no partial session a reader would accept


def test_interrupted_result_write_keeps_the_old_file(tmp_path, monkeypatch):
    from nlosloc.io.files import atomic_write

    target = tmp_path / "result.json"
    target.write_text("old")

    def half(p):
        p.write_text("ne")
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        atomic_write(target, half)
    assert target.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["result.json"]


def test_ctrl_c_exits_130_with_one_line(tmp_path, monkeypatch):
    import nlosloc.localizer

    def interrupt(*_a, **_k):
        raise KeyboardInterrupt

    monkeypatch.setattr(nlosloc.localizer, "localize", interrupt)
    rc, _, err = run_cli(["localize", str(VALID), "--out", str(tmp_path / "r.json")])
    assert rc == 130
    assert err.strip() == "nlosloc: interrupted"


# ---------------------------------------------------------------------------
# bounded on any input: one line naming the file and key, exit 2


def _toml_positions(d: Path, rows: str) -> None:
    p = d / "session.toml"
    lines = [ln if not ln.startswith("positions") else f"positions = {rows}"
             for ln in p.read_text().splitlines()]  # fmt: skip
    p.write_text("\n".join(lines) + "\n")


def _scan_lines(d: Path, edit) -> None:
    p = d / "scans.jsonl"
    objs = [json.loads(x) for x in p.read_text().splitlines() if x.strip()]
    edit(objs)
    p.write_text("\n".join(json.dumps(o) for o in objs) + "\n")


def _audio(d: Path, edit) -> None:
    a, fs = sf.read(d / "audio.wav", dtype="float32", always_2d=True)
    a, fs = edit(a, fs)
    sf.write(d / "audio.wav", a, fs, subtype="FLOAT")


def _fifo(d: Path, name: str) -> None:
    (d / name).unlink()
    os.mkfifo(d / name)


def _outside(d: Path, how: str) -> None:
    shutil.copy(d / "audio.wav", d.parent / "outside.wav")
    if how == "dotdot":
        _edit(d / "session.toml", 'file = "audio.wav"', 'file = "../outside.wav"')
    elif how == "absolute":
        _edit(d / "session.toml", 'file = "audio.wav"', f'file = "{d.parent / "outside.wav"}"')
    else:
        (d / "audio.wav").unlink()
        os.symlink(d.parent / "outside.wav", d / "audio.wav")


BIG = "9" * 400
BAD_INPUTS = {
    # case: (mutation, file named, message fragment)
    "400-digit position": (
        lambda d: _toml_positions(d, f"[[{BIG}, 0.0, 1.0], [-0.05, 0.0, 1.0], [0.0, 0.05, 1.0]]"),
        "session.toml",
        "array.positions[0][0]: expected a finite number, got an integer too large for a float",
    ),
    "400-digit range": (
        lambda d: _edit(d / "scans.jsonl", '"ranges": [2.0', f'"ranges": [{BIG}'),
        "scans.jsonl",
        "line 1: ranges[0]: expected a finite number, got an integer too large",
    ),
    "JSON nested 100000 deep": (
        lambda d: (d / "scans.jsonl").write_text("[" * 100_000 + "]" * 100_000 + "\n"),
        "scans.jsonl",
        "line 1: JSON nested more than 8 deep",
    ),
    "TOML nested deep": (
        lambda d: _toml_positions(d, "[" * 5000 + "]" * 5000),
        "session.toml",
        "malformed TOML",
    ),
    "max_range 1e30": (
        lambda d: _edit(d / "session.toml", "max_range = 6.0", "max_range = 1e30"),
        "session.toml",
        "camera.max_range: expected a number in (0, 100], got 1e+30",
    ),
    "poses at 1e30": (
        lambda d: _edit(d / "poses.csv", "0.02,0.01", "0.02,1e30"),
        "poses.csv",
        "line 3: x: expected a number in [-100000, 100000], got 1e+30",
    ),
    "range 1e308": (
        lambda d: _edit(d / "scans.jsonl", '"ranges": [2.0', '"ranges": [1e308'),
        "scans.jsonl",
        "line 1: ranges[0]: expected a number in [0, 100], got 1e+308",
    ),
    "samples above 2e19": (
        lambda d: _audio(d, lambda a, fs: (np.where(np.arange(len(a))[:, None] == 5, 3e19, a), fs)),
        "audio.wav",
        "sample magnitude 3e+19: expected at most 1e+06",
    ),
    "start_time 1e300": (
        lambda d: _edit(d / "session.toml", "start_time = 0.0", "start_time = 1e300"),
        "session.toml",
        "audio.start_time: expected a number in [-1e+10, 1e+10], got 1e+300",
    ),
    "FIFO poses": (lambda d: _fifo(d, "poses.csv"), "poses.csv", "is not a regular file"),
    "FIFO audio": (lambda d: _fifo(d, "audio.wav"), "audio.wav", "is not a regular file"),
    "FIFO scans": (lambda d: _fifo(d, "scans.jsonl"), "scans.jsonl", "is not a regular file"),
    "FIFO truth": (lambda d: _fifo(d, "truth.csv"), "truth.csv", "is not a regular file"),
    "audio ../": (lambda d: _outside(d, "dotdot"), "outside.wav", "inside the session folder"),
    "audio absolute": (
        lambda d: _outside(d, "absolute"),
        "outside.wav",
        "inside the session folder",
    ),
    "audio symlink out": (
        lambda d: _outside(d, "symlink"),
        "audio.wav",
        "inside the session folder",
    ),
    "coincident mics": (
        lambda d: _toml_positions(d, "[[0.05, 0.0, 1.0], [0.05, 0.0, 1.0], [0.0, 0.05, 1.0]]"),
        "session.toml",
        "microphones 0 and 1 are 0 mm apart (expected at least 1 mm)",
    ),
    "collinear mics": (
        lambda d: _toml_positions(d, "[[0.05, 0.0, 1.0], [-0.05, 0.0, 1.0], [0.1, 0.0, 0.5]]"),
        "session.toml",
        "the microphones are collinear in the horizontal plane",
    ),
    "two mics": (
        lambda d: _toml_positions(d, "[[0.05, 0.0, 1.0], [-0.05, 0.0, 1.0]]"),
        "session.toml",
        "expected at least 3 microphones, got 2",
    ),
    "c = 1e9": (
        lambda d: _edit(d / "session.toml", "speed_of_sound = 343.0", "speed_of_sound = 1e9"),
        "session.toml",
        "environment.speed_of_sound: expected a number in [300, 400], got 1000000000.0",
    ),
    "1-sample audio": (
        lambda d: _audio(d, lambda a, fs: (a[:1], fs)),
        "audio.wav",
        "1 samples (0.000125 s): too short to hold a sound event (expected at least 0.1 s)",
    ),
    "5000-digit integer": (
        lambda d: _edit(d / "session.toml", "max_range = 6.0", "max_range = " + "9" * 5000),
        "session.toml",
        "malformed TOML",
    ),
}


@pytest.mark.parametrize("case", sorted(BAD_INPUTS))
def test_bad_input_gives_one_line_naming_the_file(tmp_path, case):
    mutate, file, what = BAD_INPUTS[case]
    s = _copy(tmp_path)
    mutate(s)
    rc, _, err = run_cli(["localize", str(s), "--out", str(tmp_path / "r.json")], timeout=30)
    assert rc == 2, err
    line = err.strip()
    assert "\n" not in line, err
    assert line.startswith("nlosloc: error: "), err
    named = line.removeprefix("nlosloc: error: ").split(": ", 1)[0]
    assert named.endswith(file), line
    assert what in line, line
    assert not (tmp_path / "r.json").exists()


def test_speed_of_sound_outside_air_is_accepted_when_forced(tmp_path):
    s = _copy(tmp_path)
    _edit(s / "session.toml", "speed_of_sound = 343.0", "speed_of_sound = 1480.0")  # water
    out = tmp_path / "r.json"
    assert run_cli(["localize", str(s), "--out", str(out)])[0] == 2
    rc, _, err = run_cli(["localize", str(s), "--out", str(out), "--force"])
    assert_clean_outcome(rc, err, out, str(s))
    assert rc == 0


def test_scene_rates_durations_and_counts_are_bounded(tmp_path):
    from nlosloc._toml import tomllib
    from nlosloc.errors import SceneError
    from nlosloc.sim.scene import builtin_scene_text, scene_from_dict

    base = tomllib.loads(builtin_scene_text("los"))
    cases = {
        ("slam", "rate"): (1e7, "slam.rate: expected <= 1000"),
        ("camera", "rate"): (1e6, "camera.rate: expected <= 120"),
        ("simulation", "duration"): (1e9, "simulation.duration: expected <= 600"),
        ("propagation", "diffraction_duration"): (1e6, "diffraction_duration: expected <= 1"),
        ("array", "height"): (7999.0, "array.height: expected <= 10"),  # 49 s to render
    }
    for (table, key), (value, what) in cases.items():
        data = json.loads(json.dumps(base))
        data.setdefault(table, {})[key] = value
        with pytest.raises(SceneError, match=what.replace(".", r"\.")):
            scene_from_dict(data, "x.toml")
    data = json.loads(json.dumps(base))
    data["simulation"] = {"duration": 590.0, "sample_rate": 384000.0}
    with pytest.raises(SceneError, match=r"samples; expected at most 3e8"):
        scene_from_dict(data, "x.toml")
    data = json.loads(json.dumps(base))
    data.pop("events", None)
    data["target"]["times"] = list(np.arange(20_000) * 0.01)
    with pytest.raises(SceneError, match="expected 1 to 10000 entries"):
        scene_from_dict(data, "x.toml")


# ---------------------------------------------------------------------------
# nothing silently wrong


@pytest.fixture(scope="module")
def chamber_folder(tmp_path_factory):
    """The chamber (position 6) written to disk, and its result with the defaults."""
    root = tmp_path_factory.mktemp("chamber")
    folder = write_session(simulated_copy("chamber:6").session, root / "s")
    out = root / "r.json"
    rc, _, err = run_cli(["localize", str(folder), "--out", str(out)])
    assert rc == 0, err
    return folder, json.loads(out.read_text())


def _estimates(res: dict) -> np.ndarray:
    return np.array([[e["x"], e["y"]] for e in res["events"]])


@pytest.mark.parametrize("offset", [0.02, 0.05])
def test_dc_offset_changes_nothing(tmp_path, chamber_folder, offset):
    folder, base = chamber_folder
    s = _copy(tmp_path, folder)
    _audio(s, lambda a, fs: (a + np.float32(offset), fs))
    out = tmp_path / "r.json"
    rc, _, err = run_cli(["localize", str(s), "--out", str(out)])
    assert rc == 0, err
    got = json.loads(out.read_text())
    assert [e["kind"] for e in got["events"]] == [e["kind"] for e in base["events"]]
    np.testing.assert_allclose(_estimates(got), _estimates(base), atol=0.05)


def test_truncated_wav_is_said(tmp_path, chamber_folder):
    folder, base = chamber_folder
    s = _copy(tmp_path, folder)
    p = s / "audio.wav"
    data = p.read_bytes()
    p.write_bytes(data[: int(len(data) * 0.7)])
    out = tmp_path / "r.json"
    rc, _, err = run_cli(["localize", str(s), "--out", str(out)])
    assert rc == 0
    line = next(ln for ln in err.splitlines() if "audio-truncated" in ln)
    assert f"{p}: truncated" in line
    fs = sf.info(str(folder / "audio.wav")).samplerate
    n_ch = sf.info(str(folder / "audio.wav")).channels
    missing = (len(data) - int(len(data) * 0.7)) / (4 * n_ch) / fs
    said = float(line.split("the last ")[1].split(" s are missing")[0])
    assert said == pytest.approx(missing, rel=0.01)
    codes = [w["code"] for w in json.loads(out.read_text())["warnings"]]
    assert "audio-truncated" in codes


def test_malformed_truth_never_stops_a_localization(tmp_path, chamber_folder):
    folder, base = chamber_folder
    s = _copy(tmp_path, folder)
    (s / "truth.csv").write_text("t,x,y\n1,2\n")
    out = tmp_path / "r.json"
    rc, _, err = run_cli(["localize", str(s), "--out", str(out)])
    assert rc == 0
    assert f"nlosloc: warning: truth-ignored: {s / 'truth.csv'}: line 2: expected 3 values" in err
    np.testing.assert_allclose(_estimates(json.loads(out.read_text())), _estimates(base))
    rc, _, err = run_cli(["evaluate", str(out), str(s)])  # evaluation does need it
    assert rc == 2
    assert err.strip() == f"nlosloc: error: {s / 'truth.csv'}: line 2: expected 3 values, got 2"


def test_no_event_is_said(tmp_path, chamber_folder):
    folder, _ = chamber_folder
    s = _copy(tmp_path, folder)
    _audio(s, lambda a, fs: (np.zeros_like(a), fs))
    out = tmp_path / "r.json"
    rc, _, err = run_cli(["localize", str(s), "--out", str(out)])
    assert rc == 0
    assert "nlosloc: warning: no-events:" in err
    res = json.loads(out.read_text())
    assert res["events"] == []
    assert [w["code"] for w in res["warnings"]] == ["no-events"]
    assert run_cli(["localize", str(s), "--out", str(out), "--strict"])[0] == 2


def test_a_dropped_event_is_said(tmp_path, chamber_folder, monkeypatch):
    """A detected event without arrivals: in the result and on stderr, in no verdict."""
    import nlosloc.audio.frontend as fe

    folder, base = chamber_folder
    real = fe.extract_arrivals
    calls = []

    def second_lost(audio, fs, start, *a, **k):
        calls.append(start)
        return ([], None) if len(calls) == 2 else real(audio, fs, start, *a, **k)

    monkeypatch.setattr(fe, "extract_arrivals", second_lost)
    out = tmp_path / "r.json"
    rc, _, err = run_cli(["localize", str(folder), "--out", str(out)])
    assert rc == 0
    res = json.loads(out.read_text())
    assert len(res["events"]) == len(base["events"]) - 1
    dropped = [w for w in res["warnings"] if w["code"] == "event-dropped"]
    assert len(dropped) == 1
    t = dropped[0]["t0"]
    assert t == pytest.approx(calls[1] / read_session(folder).sample_rate, abs=1e-9)
    # it lies between the events kept before and after it
    assert base["events"][0]["t"] < t + 0.01 < base["events"][2]["t"]
    assert f"nlosloc: warning: event-dropped: event at t = {t:.3f} s dropped: no arrival" in err
    assert not any("event-dropped" in str(e["reasons"]) for e in res["events"])


# ---------------------------------------------------------------------------
# valid recordings never crash: the full-wave dev sessions through every command

FULLWAVE = Path(__file__).resolve().parents[2] / "shared" / "fullwave" / "sessions"


@pytest.mark.slow
@pytest.mark.skipif(not FULLWAVE.is_dir(), reason="no ../shared/fullwave")
@pytest.mark.parametrize("name", ["pillar-3", "doorway-2", "thick-1", "tee-1"])
def test_fullwave_sessions_through_every_command(tmp_path, name):
    s = FULLWAVE / name
    out = tmp_path / "r.json"
    figures = ["--plot", str(tmp_path / "figs"), "--belief", str(tmp_path / "b.npz")]
    for argv in (
        ["localize", str(s), "--out", str(out), *(figures if name == "pillar-3" else [])],
        ["evaluate", str(out), str(s), "--json", str(tmp_path / "e.json")],
        ["inspect", str(s), "--json", str(tmp_path / "i.json")],
    ):
        rc, _, err = run_cli(argv, timeout=300)
        assert rc == 0, (argv, err)
    res = json.loads(out.read_text())
    assert len(res["events"]) == len(read_session(s).truth)  # one estimate per click
    if name == "pillar-3":
        assert len(list((tmp_path / "figs").glob("*.png"))) >= 3
        assert len(np.load(tmp_path / "b.npz")["posteriors"]) == 3
    assert all(math.isfinite(e["x"]) and math.isfinite(e["y"]) for e in res["events"])


# ---------------------------------------------------------------------------
# fuzz: every file of a tiny valid session, mutated

TOKENS = [
    "", "0", "-0", "1e308", "-1e308", "1e-320", "NaN", "Infinity", "nan", "inf", BIG,
    "null", "true", '"x"', "[", "]", "{", "}", ",", "\n", "\x00", "\xff", "[[[[[[[[[[",
    "../", "/dev/zero", "4294967295", "-1",
]  # fmt: skip


@st.composite
def mutations(draw):
    name = draw(st.sampled_from(FILES))
    data = (VALID / name).read_bytes()
    kind = draw(st.sampled_from(["replace", "insert", "delete", "truncate", "flip"]))
    i = draw(st.integers(0, max(len(data) - 1, 0)))
    if kind == "truncate":
        return name, data[:i]
    if kind == "flip":
        j = draw(st.integers(0, 255))
        return name, data[:i] + bytes([j]) + data[i + 1 :]
    if kind == "delete":
        n = draw(st.integers(1, 64))
        return name, data[:i] + data[i + n :]
    tok = draw(st.sampled_from(TOKENS)).encode("utf-8", "surrogateescape")
    n = draw(st.integers(1, 8)) if kind == "replace" else 0
    return name, data[:i] + tok + data[i + n :]


@settings(
    max_examples=200,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(mutation=mutations())
def test_fuzz_every_session_file(tmp_path_factory, mutation):
    name, content = mutation
    root = tmp_path_factory.mktemp("fuzz")
    s = _copy(root)
    (s / name).write_bytes(content)
    before = {p.relative_to(root): p.read_bytes() for p in root.rglob("*") if p.is_file()}
    out = root / "out" / "r.json"
    rc, _, err = run_cli(["localize", str(s), "--out", str(out)], timeout=60)
    assert "Traceback" not in err
    assert_clean_outcome(rc, err, out, str(s))
    after = {p.relative_to(root): p.read_bytes() for p in root.rglob("*") if p.is_file()}
    new = set(after) - set(before)
    assert new <= {Path("out") / "r.json"}, new  # nothing written outside --out
    assert {k: after[k] for k in before} == before  # the session untouched


# ---------------------------------------------------------------------------
# walks of any length: the grid follows the robot


def test_follow_window_slides_with_the_robot_and_no_further():
    from nlosloc.localizer import follow_window

    nan = np.full(2, np.nan)
    lo0, hi0 = np.array([0.0, -3]), np.array([20.0, 3])
    # short of the largest side: everything seen
    lo, hi = follow_window(lo0, hi0, np.array([10.0, 0]), 4, nan, 24)
    np.testing.assert_allclose([lo, hi], [[0, -3], [20, 3]])
    # past it: a 24 m window holding the robot and 4 m about it
    seen_lo, seen_hi = np.array([-4.0, -3]), np.array([34.0, 3])
    lo, hi = follow_window(seen_lo, seen_hi, np.array([30.0, 0]), 4, lo0, 24)
    np.testing.assert_allclose([lo, hi], [[10, -3], [34, 3]])  # moved 10 m: the robot at 30 + 4
    # the robot back inside the previous window: it stays put
    lo2, _ = follow_window(seen_lo, seen_hi, np.array([25.0, 0]), 4, lo, 24)
    np.testing.assert_allclose(lo2, lo)
    # never past what was seen
    lo3, hi3 = follow_window(seen_lo, seen_hi, np.array([33.0, 0]), 4, lo, 24)
    np.testing.assert_allclose([lo3[0], hi3[0]], [10, 34])


@pytest.mark.slow
def test_a_40_m_walk_keeps_the_target_on_the_grid(tmp_path):
    """A 40 m corridor walk to a target in view at its end (a 24 m grid at most a side)."""
    scene = Path(__file__).parent / "fixtures" / "long-walk.toml"
    s = tmp_path / "s"
    assert run_cli(["simulate", str(scene), "--out", str(s)], timeout=300)[0] == 0
    out = tmp_path / "r.json"
    rc, _, err = run_cli(["localize", str(s), "--out", str(out)], timeout=300)
    assert rc == 0, err
    res = json.loads(out.read_text())
    truth = read_session(s).truth
    assert len(res["events"]) == 3
    last = res["events"][-1]
    assert math.hypot(last["x"] - truth[-1, 1], last["y"] - truth[-1, 2]) < 0.3
    assert res["config"]["max_extent"] == 24.0


# ---------------------------------------------------------------------------
# the fault cases (nlosloc bench --only faults)


@pytest.mark.slow
def test_faults_on_the_chamber_are_harmless_or_flagged():
    from nlosloc.bench.faults import all_faults, bench_faults, fault_tables

    chosen = [f for f in all_faults() if f.name in ("dc-0.05", "channels-reversed", "truncated")]
    res = bench_faults(scenes=("chamber:6",), faults=chosen)
    got = {r["fault"]: r for r in res["rows"]}
    assert got["dc-0.05"]["outcome"] == "harmless"
    base = res["base"]["chamber:6"]["errors"]
    np.testing.assert_allclose(got["dc-0.05"]["errors"], base, atol=0.01)
    # a reversed ring is a mirrored array: >1 m off, and no event of it is called ok
    rev = got["channels-reversed"]
    assert min(rev["errors"]) > 1.0
    assert rev["outcome"] == "flagged"
    assert "ok" not in rev["status"]
    # the last click lost with the file's end, and said
    assert len(got["truncated"]["errors"]) == len(base) - 1
    assert got["truncated"]["warnings"] == ["audio-truncated"]
    assert got["truncated"]["outcome"] == "flagged"
    title, cols, rows = fault_tables(res)[0]
    assert "0 silent" in title
    assert len(rows) == 3


@pytest.mark.slow
def test_ctrl_c_stops_the_benchs_workers():
    """Ctrl-C reaches the whole process group: the parent stops its workers and exits."""
    import subprocess
    import sys
    import time

    code = (
        "import time, sys\n"
        "from nlosloc.bench.parallel import run_map\n"
        "try:\n"
        "    run_map(time.sleep, [60, 60, 60], jobs=2)\n"
        "except KeyboardInterrupt:\n"
        "    sys.exit(130)\n"
    )
    p = subprocess.Popen(
        [sys.executable, "-c", code],
        start_new_session=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
        stderr=subprocess.PIPE,
        text=True,
    )
    time.sleep(6)  # the workers spawned and sleeping in their jobs
    os.killpg(p.pid, signal.SIGINT)
    t0 = time.monotonic()
    try:
        _, err = p.communicate(timeout=20)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
    assert p.returncode == 130, err
    assert time.monotonic() - t0 < 10
    assert "Traceback" not in err


def test_side_files_are_bounded_too(tmp_path):
    """--config, --calibration and the result to evaluate: FIFOs and deep JSON are one line."""
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    deep = tmp_path / "deep.json"
    deep.write_text("[" * 100_000 + "]" * 100_000)
    out = str(tmp_path / "r.json")
    cases = [
        (["localize", str(VALID), "--out", out, "--config", str(fifo)], "no such config file"),
        (
            ["localize", str(VALID), "--out", out, "--method", "paper", "--calibration", str(fifo)],
            "not a regular file",
        ),
        (
            ["localize", str(VALID), "--out", out, "--method", "paper", "--calibration", str(deep)],
            "not a JSON file",
        ),
        (["evaluate", str(fifo), str(VALID)], "no such result file"),
        (["evaluate", str(deep), str(VALID)], "not JSON"),
    ]
    for argv, what in cases:
        rc, _, err = run_cli(argv, timeout=20)
        assert rc == 2, (argv, err)
        assert err.count("\n") == 1, err
        assert what in err, err


# ---------------------------------------------------------------------------
# the microphones' positions from the recording (nlosloc calibrate-array)


def _plane_wave_tdoas(xy: np.ndarray, azimuths, c: float = 343.0) -> list[np.ndarray]:
    """Exact TDOAs ``tau[i, j] = t_j - t_i`` of plane waves arriving from ``azimuths``."""
    out = []
    for az in azimuths:
        s = -np.array([np.cos(az), np.sin(az)]) / c  # the wave travels away from the source
        t = xy @ s
        out.append(t[None, :] - t[:, None])
    return out


def test_fit_array_recovers_what_no_affine_map_explains():
    from nlosloc.checks.geometry import fit_array

    rng = np.random.default_rng(0)
    phi = np.arange(8) * np.pi / 4
    true = np.column_stack([0.1 * np.cos(phi), 0.1 * np.sin(phi), np.ones(8)])
    taus = _plane_wave_tdoas(true[:, :2], np.linspace(0, 2 * np.pi, 12, endpoint=False))
    # an affine error (stretch, shear, shift) moves no TDOA against its plane wave: unseen
    affine = true.copy()
    affine[:, :2] = true[:, :2] @ np.array([[1.02, 0.01], [0.0, 0.99]]) + [0.003, -0.002]
    fit = fit_array(taus, affine)
    np.testing.assert_allclose(fit.positions, affine, atol=1e-9)
    assert fit.misfit_declared < 1e-12
    # any other error is found, to the micron, in the declared array's affine frame
    bad = true.copy()
    bad[:, :2] += rng.normal(0, 0.005, (8, 2))
    fit = fit_array(taus, bad)
    h = np.column_stack([true[:, :2], np.ones(8)])
    frame, *_ = np.linalg.lstsq(h, bad[:, :2], rcond=None)  # the affine frame the fit keeps
    np.testing.assert_allclose(fit.positions[:, :2], h @ frame, atol=1e-6)
    assert fit.misfit_fitted < 1e-3 * fit.misfit_declared
    assert fit.spread == pytest.approx(np.sqrt(0.5), abs=0.02)  # evenly around (in its frame)
    np.testing.assert_array_equal(fit.order, np.arange(8))
    # channels 2 and 5 swapped: the fitted positions sit where the manifest puts the other
    perm = np.arange(8)
    perm[[2, 5]] = [5, 2]
    fit = fit_array([t[np.ix_(perm, perm)] for t in taus], true)
    np.testing.assert_array_equal(fit.order, perm)


def test_one_direction_leaves_the_positions_unfitted():
    from nlosloc.checks.geometry import fit_array

    phi = np.arange(8) * np.pi / 4
    true = np.column_stack([0.1 * np.cos(phi), 0.1 * np.sin(phi), np.ones(8)])
    fit = fit_array(_plane_wave_tdoas(true[:, :2], [0.3] * 5), true)
    assert fit.spread < 1e-6


@pytest.fixture(scope="module")
def claps(tmp_path_factory):
    """Claps from 12 directions about an 8-mic ring, simulated, and the front end's events."""
    from nlosloc.audio.frontend import analyse_audio

    root = tmp_path_factory.mktemp("claps")
    scene = Path(__file__).parent / "fixtures" / "claps-around.toml"
    assert run_cli(["simulate", str(scene), "--out", str(root / "s")])[0] == 0
    s = read_session(root / "s")
    return root / "s", s, analyse_audio(s)


@pytest.mark.slow
def test_array_geometry_is_checked_and_calibrated_from_claps(claps, tmp_path):
    import copy

    from nlosloc.checks.geometry import calibrate_array, check_array_geometry

    folder, session, analyses = claps
    assert check_array_geometry(session, analyses) == []  # as built: nothing to say
    rng = np.random.default_rng(1)
    bad = copy.deepcopy(session)
    bad.array = session.array + rng.normal(0, 0.003, session.array.shape) * [1, 1, 0]
    found = check_array_geometry(bad, analyses)
    assert [f.code for f in found] == ["array-geometry"]
    fit = calibrate_array(bad, analyses)
    assert fit.n_events >= 12
    # the shape the fit found against the truth, up to the affine map the data cannot see
    h = np.column_stack([fit.positions[:, :2], np.ones(8)])
    a, *_ = np.linalg.lstsq(h, session.array[:, :2], rcond=None)
    residual = np.linalg.norm(h @ a - session.array[:, :2], axis=1)
    hd = np.column_stack([bad.array[:, :2], np.ones(8)])
    ad, *_ = np.linalg.lstsq(hd, session.array[:, :2], rcond=None)
    declared = np.linalg.norm(hd @ ad - session.array[:, :2], axis=1)
    assert residual.max() < 1e-3  # the simulator's claps: 0.6 mm
    assert declared.max() > 2e-3
    # the command prints the positions to paste and writes them
    out = tmp_path / "array.json"
    s = _copy(tmp_path, folder)
    _toml_positions(s, json.dumps(bad.array.tolist()))
    rc, text, err = run_cli(["calibrate-array", str(s), "--out", str(out)])
    assert rc == 0, err
    assert "[array] positions = " in text
    np.testing.assert_allclose(json.loads(out.read_text())["positions"], fit.positions, atol=1e-4)
    rc, _, err = run_cli(["calibrate-array", str(VALID)])
    assert rc == 2
    assert "nothing to fit" in err or "record claps from around the array" in err


@pytest.fixture(scope="module")
def valid_result(tmp_path_factory):
    """``nlosloc localize`` of the chamber: the result file the evaluate fuzz mutates."""
    root = tmp_path_factory.mktemp("result")
    folder = write_session(simulated_copy("chamber:6").session, root / "s")
    assert run_cli(["localize", str(folder), "--out", str(root / "r.json")])[0] == 0
    return folder, (root / "r.json").read_bytes()


@settings(
    max_examples=100,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(data=st.data())
def test_fuzz_the_result_evaluate_reads(tmp_path_factory, valid_result, data):
    folder, text = valid_result
    i = data.draw(st.integers(0, len(text) - 1))
    tok = data.draw(st.sampled_from(TOKENS)).encode("utf-8", "surrogateescape")
    cut = data.draw(st.integers(0, 16))
    root = tmp_path_factory.mktemp("ev")
    (root / "r.json").write_bytes(text[:i] + tok + text[i + cut :])
    rc, _, err = run_cli(["evaluate", str(root / "r.json"), str(folder)], timeout=30)
    assert rc in (0, 2), err
    assert "Traceback" not in err
    if rc == 2:
        assert err.count("\n") == 1, err
        assert str(root / "r.json") in err, err


@pytest.mark.parametrize(
    ("spec", "code"), [("chamber:6", "detection-elsewhere"), ("los", "estimate-off-sound")]
)
def test_a_false_person_in_view_is_never_ok(spec, code):
    """A poster 2 m ahead, detected in every frame: the estimates move, none is called ok."""
    from nlosloc.bench.faults import all_faults
    from nlosloc.localizer import localize

    fault = next(f for f in all_faults() if f.name == "false-detection")
    session = simulated_copy(spec).session
    clean = localize(session)
    bad = localize(fault.apply(session, np.random.default_rng(0), {}))
    moved = [np.hypot(a.x - b.x, a.y - b.y) for a, b in zip(clean.events, bad.events, strict=True)]
    assert max(moved) > 1.0  # the camera's evidence outweighs the clicks
    for e, d in zip(bad.events, moved, strict=True):
        if d > 0.5:
            assert e.verdict.status != "ok", e.verdict.line()
    codes = {r.code for e in bad.events for r in e.verdict.reasons}
    assert code in codes


def test_the_reader_removes_dc_in_place(tmp_path, chamber_folder):
    folder, _ = chamber_folder
    s = _copy(tmp_path, folder)
    _audio(s, lambda a, fs: (a + np.float32([0.05, -0.02, 0, 0, 0, 0, 0, 0.01]), fs))
    kept = read_session(s, remove_dc=False).audio
    np.testing.assert_allclose(np.median(kept, axis=0)[:2], [0.05, -0.02], atol=1e-3)
    audio = read_session(s).audio
    assert audio.dtype == np.float32
    np.testing.assert_allclose(np.median(audio, axis=0), 0.0, atol=1e-4)
    clean = read_session(folder).audio  # no offset that matters: the file's samples exactly
    np.testing.assert_array_equal(clean, read_session(folder, remove_dc=False).audio)
