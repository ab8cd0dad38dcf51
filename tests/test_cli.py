"""The ``nlosloc`` command line: version, scene list, simulate, and clean errors (exit 2)."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
import soundfile as sf

from nlosloc import __version__
from nlosloc._toml import tomllib
from nlosloc.cli import main
from nlosloc.io import read_session
from nlosloc.sim.scene import builtin_scene_names, load_scene
from test_scene import BAD_IDS, BAD_SCENES, write_scene

SESSION_FILES = ["session.toml", "audio.wav", "poses.csv", "scans.jsonl", "truth.csv"]


def assert_clean_error(err: str, name: str | None = None):
    """Exactly one stderr line ``nlosloc: error: ...`` naming ``name``, no traceback."""
    assert "Traceback" not in err
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert err.endswith("\n")
    assert lines[0].startswith("nlosloc: error: ")
    if name is not None:
        assert name in lines[0]


def test_version(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert out.strip() == f"nlosloc {__version__}"


def test_no_command_prints_help(capsys):
    assert main([]) == 0
    assert "usage: nlosloc" in capsys.readouterr().out


def test_scenes(capsys):
    assert main(["scenes"]) == 0
    out = capsys.readouterr().out
    lines = out.splitlines()
    names = builtin_scene_names()
    assert len(lines) == len(names)
    for name, line in zip(names, lines, strict=True):
        assert line.split()[0] == name
        assert len(line.split()) > 1  # and a description


def test_simulate_builtin(tmp_path, capsys):
    out = tmp_path / "ch2"
    assert main(["simulate", "chamber:2", "--out", str(out)]) == 0
    for name in SESSION_FILES:
        assert (out / name).is_file(), name
    assert not (out / "scene.png").exists()
    captured = capsys.readouterr()
    assert captured.err == ""
    assert f"wrote session {out}" in captured.out

    manifest = tomllib.loads((out / "session.toml").read_text())
    assert manifest["format"] == "nlosloc-session/1"
    assert manifest["generator"]["scene"] == "chamber"
    info = sf.info(str(out / "audio.wav"))
    assert (info.channels, info.samplerate) == (8, 48000)
    assert info.frames == 2 * 48000
    session = read_session(out)
    scene = load_scene("chamber:2")
    np.testing.assert_array_equal(session.truth[:, 1:], [e.position[:2] for e in scene.events])
    # the truth paths beside the session: one JSON line per event
    lines = (out / "truth_paths.jsonl").read_text().splitlines()
    assert [json.loads(ln)["event"] for ln in lines] == [0, 1, 2]


def test_simulate_seed_changes_noise(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    scene = write_scene(tmp_path, {"noise.rms": 0.01})
    assert main(["simulate", str(scene), "--out", str(a)]) == 0
    assert main(["simulate", str(scene), "--out", str(b), "--seed", "7"]) == 0
    assert tomllib.loads((b / "session.toml").read_text())["generator"]["seed"] == 7
    xa, xb = sf.read(a / "audio.wav")[0], sf.read(b / "audio.wav")[0]
    assert xa.shape == xb.shape
    assert not np.array_equal(xa, xb)


def test_simulate_plot(tmp_path, capsys):
    out = tmp_path / "mini"
    scene = write_scene(tmp_path)  # 0.3 s, 4 mics: quick
    assert main(["simulate", str(scene), "--out", str(out), "--plot"]) == 0
    for name in [*SESSION_FILES, "scene.png"]:
        assert (out / name).is_file(), name
    import matplotlib.image as mpimg

    img = mpimg.imread(out / "scene.png")
    assert img.shape == (715, 1650, 4)  # the scene and the signals, 15 x 6.5 in at 110 dpi
    assert img[..., :3].std() > 0.05
    assert "wrote figure" in capsys.readouterr().out


@pytest.mark.parametrize("case", BAD_SCENES, ids=BAD_IDS)
def test_simulate_bad_scene_exits_2(case, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    spec, name = case.make(tmp_path)
    out = tmp_path / "out"
    assert main(["simulate", spec, "--out", str(out)]) == 2
    captured = capsys.readouterr()
    assert_clean_error(captured.err, name)
    assert captured.out == ""
    assert not out.exists()  # nothing written on bad input


def test_unreadable_source_wav_exits_2(tmp_path, capsys):
    # a file that exists but is not a WAV: found when the simulator reads it
    (tmp_path / "junk.wav").write_bytes(b"RIFF\x00\x00\x00\x00WAVEjunk")
    scene = write_scene(tmp_path, {"source": {"signal": "wav", "file": "junk.wav"}})
    assert main(["simulate", str(scene), "--out", str(tmp_path / "out")]) == 2
    assert_clean_error(capsys.readouterr().err, "junk.wav")


def test_negative_seed_exits_2(capsys, tmp_path):
    assert main(["simulate", "los", "--out", str(tmp_path / "o"), "--seed", "-1"]) == 2
    assert_clean_error(capsys.readouterr().err, "--seed")


def test_out_is_a_file_exits_2(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    scene = write_scene(tmp_path)
    assert main(["simulate", str(scene), "--out", str(blocker / "sub")]) == 2
    assert_clean_error(capsys.readouterr().err, str(blocker))


def test_subprocess_unknown_scene(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "nlosloc.cli", "simulate", "nosuchscene", "--out", "X"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 2
    assert proc.stdout == ""
    assert_clean_error(proc.stderr, "nosuchscene")
    assert not (tmp_path / "X").exists()
