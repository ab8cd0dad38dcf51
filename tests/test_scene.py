"""Scene loading: the built-in scenes, and one clean one-line error per kind of bad input.

The bad-input table ``BAD_SCENES`` (and the ``write_scene`` helper) is shared with
``test_cli.py``, which runs the same cases through ``nlosloc simulate``.
"""

from __future__ import annotations

import copy
import json
import re
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np
import pytest
import soundfile as sf

from nlosloc.errors import SceneError
from nlosloc.sim.scene import builtin_scene_names, load_scene, mic_positions
from nlosloc.sim.simulate import simulate

# ---------------------------------------------------------------------------
# a minimal valid scene, written as TOML, with one key overridden per test

DELETE = object()  # override value that removes the key

BASE_SCENE = {
    "name": "mini",
    "description": "a small valid scene for tests",
    "simulation": {"sample_rate": 16000, "speed_of_sound": 343.0, "duration": 0.3, "seed": 0},
    "walls": [
        {"name": "screen", "points": [[2.0, -1.0], [2.0, 1.0]], "thickness": 0.0},
        {"name": "block", "points": [[-1.0, 2.0], [3.0, 2.0]], "thickness": 0.2},
    ],
    "array": {"layout": "ring", "count": 4, "radius": 0.1, "height": 1.0},
    "camera": {"max_range": 6.0, "rate": 10.0},
    "robot": {"pose": [0.0, 0.0, 0.0]},
    "source": {"signal": "clicker", "level": 1.0},
    "target": {"height": 1.0, "position": [1.0, 0.5], "times": [0.1]},
    "noise": {"rms": 0.0},
}


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int | float):
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(type(v))


def _is_table_array(v) -> bool:
    return isinstance(v, list) and bool(v) and all(isinstance(x, dict) for x in v)


def to_toml(data: dict) -> str:
    """Serialize the small subset of TOML that scenes use."""
    lines = [
        f"{k} = {_toml_value(v)}"
        for k, v in data.items()
        if not isinstance(v, dict) and not _is_table_array(v)
    ]
    for k, v in data.items():
        if isinstance(v, dict):
            lines += ["", f"[{k}]"] + [f"{kk} = {_toml_value(vv)}" for kk, vv in v.items()]
    for k, v in data.items():
        if _is_table_array(v):
            for item in v:
                lines += ["", f"[[{k}]]"] + [f"{kk} = {_toml_value(vv)}" for kk, vv in item.items()]
    return "\n".join(lines) + "\n"


def scene_dict(overrides: dict | None = None) -> dict:
    """``BASE_SCENE`` with dotted keys (``"walls.0.points"``) set, or removed with ``DELETE``."""
    data = copy.deepcopy(BASE_SCENE)
    for dotted, value in (overrides or {}).items():
        *parents, last = dotted.split(".")
        node = data
        for p in parents:
            node = node[int(p)] if isinstance(node, list) else node.setdefault(p, {})
        if isinstance(node, list):
            node[int(last)] = value
        elif value is DELETE:
            del node[last]
        else:
            node[last] = value
    return data


def write_scene(tmp_path: Path, overrides: dict | None = None, text: str | bytes | None = None):
    """Write ``tmp_path/scene.toml`` (``BASE_SCENE`` plus overrides, or raw text) -> its path."""
    path = tmp_path / "scene.toml"
    if text is None:
        text = to_toml(scene_dict(overrides))
    path.write_bytes(text.encode() if isinstance(text, str) else text)
    return path


# ---------------------------------------------------------------------------
# bad input: one row per kind of mistake


@dataclass(frozen=True)
class BadScene:
    """A bad scene and the message it must produce.

    ``pattern`` is a regular expression searched in the message; ``{file}`` in it
    stands for the (escaped) file name that the message must name: the scene file
    for ``overrides``/``text`` cases, else ``file`` as given.
    """

    id: str
    pattern: str
    overrides: dict | None = None
    text: str | bytes | None = None
    spec: str | None = None  # a built-in scene spec instead of a file
    file: str | None = None  # the name the message gives for a spec

    def make(self, tmp_path: Path) -> tuple[str, str]:
        """Create the input; return ``(spec, name the message must contain)``."""
        if self.spec is not None:
            return self.spec, self.file or self.spec
        path = write_scene(tmp_path, self.overrides, self.text)
        return str(path), str(path)

    def regex(self, file: str) -> str:
        return self.pattern.replace("{file}", re.escape(file))


MALFORMED_TOML = 'name = "broken"\n\n[simulation\nsample_rate = 16000\n'

BAD_SCENES = [
    BadScene("malformed-toml", r"^{file}: malformed TOML: .*line 3", text=MALFORMED_TOML),
    BadScene("not-utf8", r"^{file}: not a text file", text=b'name = "\xff"\n'),
    BadScene("unknown-name", r"unknown scene 'nosuchscene'", spec="nosuchscene"),
    BadScene("missing-file", r"^{file}: no such scene file", spec="nope.toml"),
    BadScene(
        "position-0",
        r"^{file}: target\.position: expected a position number in 1\.\.9, got 0",
        spec="chamber:0",
        file="builtin:chamber",
    ),
    BadScene(
        "position-10",
        r"^{file}: target\.position: expected a position number in 1\.\.9, got 10",
        spec="chamber:10",
        file="builtin:chamber",
    ),
    BadScene("position-not-int", r"^{file}: expected NAME:K", spec="chamber:x"),
    BadScene(
        "no-numbered-positions",
        r"^{file}: target\.position: the scene has no numbered target positions",
        spec="los:1",
        file="builtin:los",
    ),
    BadScene(
        "zero-length-wall",
        r"^{file}: walls\[0\]\.points: wall of zero length",
        {"walls.0.points": [[2.0, 1.0], [2.0, 1.0]]},
    ),
    BadScene(
        "target-in-thick-wall",
        r"^{file}: target\.position: target at \(1, 2\.05\) is inside wall 'block'",
        {"target.position": [1.0, 2.05]},
    ),
    BadScene(
        "event-in-thick-wall",
        r"^{file}: events\[1\]\.position: target at \(0\.5, 1\.95\) is inside wall 'block'",
        {
            "target.times": DELETE,
            "events": [{"t": 0.1}, {"t": 0.2, "position": [0.5, 1.95]}],
        },
    ),
    BadScene(
        "target-on-thin-screen",
        r"^{file}: target\.position: target at \(2, 0\) is inside wall 'screen'",
        {"target.position": [2.0, 0.0]},
    ),
    BadScene(
        # the ring's microphone 1 (at +y) is 5 cm deep in the 0.2 m thick wall at y = 2
        "mic-in-thick-wall",
        r"^{file}: array: microphone 1 at \(0\.000, 1\.950\) is inside wall 'block'",
        {"robot.pose": [0.0, 1.85, 0.0]},
    ),
    BadScene(
        # the robot walks into the wall during the session
        "mic-in-wall-on-trajectory",
        r"^{file}: array: microphone \d .* is inside wall 'block'",
        {"robot": {"waypoints": [[0.0, 0.0], [0.0, 1.85]], "speed": 10.0}},
    ),
    BadScene("negative-noise", r"^{file}: noise\.rms: expected >= 0, got -1", {"noise.rms": -1.0}),
    BadScene(
        "negative-reflection",
        r"^{file}: walls\[1\]\.reflection: expected >= 0, got -0\.1",
        {"walls.1.reflection": -0.1},
    ),
    BadScene(
        "reflection-above-1",
        r"^{file}: walls\[0\]\.reflection: expected <= 1, got 1\.5",
        {"walls.0.reflection": 1.5},
    ),
    BadScene(
        "string-for-number",
        r"^{file}: simulation\.sample_rate: expected a number, got 'fast'",
        {"simulation.sample_rate": "fast"},
    ),
    BadScene(
        "string-in-number-list",
        r"^{file}: target\.times: expected a list of numbers",
        {"target.times": [0.1, "later"]},
    ),
    BadScene(
        "string-in-pose",
        r"^{file}: robot\.pose: expected a list of numbers",
        {"robot.pose": ["here", 0.0, 0.0]},
    ),
    BadScene(
        "thin-polyline",
        r"^{file}: walls\[0\]\.thickness: expected > 0 for a polyline wall",
        {"walls.0.points": [[2.0, -1.0], [2.0, 0.0], [2.5, 1.0]]},
    ),
    BadScene(
        "times-not-increasing",
        r"^{file}: target\.times: expected increasing times",
        {"target.times": [0.2, 0.1]},
    ),
    BadScene(
        "events-not-increasing",
        r"^{file}: events: expected increasing times",
        {"target.times": DELETE, "events": [{"t": 0.2}, {"t": 0.1}]},
    ),
    BadScene(
        "missing-target-position",
        r"^{file}: target\.position: missing required key",
        {"target.position": DELETE},
    ),
    BadScene(
        "missing-wav",
        r"^{file}: source\.file: no such WAV file: .*no_such\.wav",
        {"source": {"signal": "wav", "file": "no_such.wav"}},
    ),
    BadScene(
        "wav-without-file",
        r"^{file}: source\.file: missing required key",
        {"source": {"signal": "wav"}},
    ),
    BadScene(
        "duration-before-last-event",
        r"^{file}: simulation\.duration: expected longer than the last event",
        {"simulation.duration": 0.05},
    ),
]
BAD_IDS = [c.id for c in BAD_SCENES]


@pytest.mark.parametrize("case", BAD_SCENES, ids=BAD_IDS)
def test_bad_scene_raises_one_line_scene_error(case, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    spec, file = case.make(tmp_path)
    with pytest.raises(SceneError, match=case.regex(file)) as err:
        load_scene(spec)
    msg = str(err.value)
    assert "\n" not in msg
    assert file in msg


def test_scene_dict_helper_is_valid_as_is(tmp_path):
    scene = load_scene(write_scene(tmp_path))
    assert scene.name == "mini"
    assert len(scene.walls) == 2
    assert len(scene.array) == 4
    assert [e.t for e in scene.events] == [0.1]
    np.testing.assert_array_equal(scene.events[0].position, [1.0, 0.5, 1.0])
    assert scene.source_file == str(tmp_path / "scene.toml")


def test_unknown_name_lists_the_builtins():
    with pytest.raises(SceneError) as err:
        load_scene("nosuchscene")
    for name in builtin_scene_names():
        assert name in str(err.value)


# ---------------------------------------------------------------------------
# the built-in scenes


def test_builtin_names():
    assert {"chamber", "corridor", "los"} <= set(builtin_scene_names())


def test_chamber_default():
    scene = load_scene("chamber")
    assert scene.name == "chamber"
    assert scene.source_file == "builtin:chamber"
    assert scene.array.shape == (8, 3)
    assert len(scene.events) == 3
    assert [e.t for e in scene.events] == [0.3, 0.9, 1.5]
    assert scene.positions.shape == (9, 2)
    assert [w.name for w in scene.walls] == ["occluder", "reflector"]
    assert all(w.thickness == 0 for w in scene.walls)
    # default position 5
    for e in scene.events:
        np.testing.assert_array_equal(e.position, [*scene.positions[4], 1.0])
    assert scene.sample_rate == 48000
    assert scene.duration == 2.0
    assert scene.noise_rms == 0.0005


@pytest.mark.parametrize("k", range(1, 10))
def test_chamber_positions(k):
    scene = load_scene(f"chamber:{k}")
    assert scene.array.shape == (8, 3)
    assert len(scene.events) == 3
    assert len(scene.walls) == 2
    assert scene.positions.shape == (9, 2)
    for e in scene.events:
        np.testing.assert_array_equal(e.position[:2], scene.positions[k - 1])


def test_chamber_ring_geometry():
    scene = load_scene("chamber")
    r = np.hypot(scene.array[:, 0], scene.array[:, 1])
    np.testing.assert_allclose(r, 0.10)
    np.testing.assert_allclose(scene.array[:, 2], 1.0)
    pose = scene.trajectory.pose(0.0)[0]
    np.testing.assert_allclose(pose, [0.0, 0.0, np.deg2rad(25.0)])
    mics = mic_positions(scene.array, pose)
    np.testing.assert_allclose(mics[0, :2], 0.1 * np.array([np.cos(pose[2]), np.sin(pose[2])]))


def test_corridor():
    scene = load_scene("corridor")
    assert scene.array.shape == (8, 3)
    assert len(scene.events) == 5
    assert [e.t for e in scene.events] == [1.0, 3.0, 5.0, 7.0, 9.0]
    assert len(scene.walls) == 2
    assert all(w.thickness == 0.2 for w in scene.walls)
    assert all(len(w.points) == 3 for w in scene.walls)
    assert scene.trajectory.waypoints.shape == (2, 2)
    assert scene.trajectory.speed == 0.4
    assert scene.positions.shape == (0, 2)
    for e in scene.events:
        np.testing.assert_array_equal(e.position, [7.0, 5.0, 1.0])
    assert scene.duration > scene.events[-1].t


def test_los():
    scene = load_scene("los")
    assert scene.array.shape == (8, 3)
    assert len(scene.events) == 3
    assert len(scene.walls) == 1
    assert scene.walls[0].thickness == 0.1
    assert scene.walls[0].outline().shape[0] >= 4  # a thick wall is a polygon
    np.testing.assert_array_equal(scene.events[0].position, [3.0, 0.5, 1.0])


@pytest.mark.parametrize("name", ["chamber", "corridor", "los"])
def test_builtin_loads_from_a_copied_file(name, tmp_path):
    src = resources.files("nlosloc.sim") / "scenes" / f"{name}.toml"
    path = tmp_path / f"{name}.toml"
    path.write_text(src.read_text())
    a, b = load_scene(name), load_scene(path)
    assert b.source_file == str(path)
    assert len(a.events) == len(b.events)
    assert len(a.walls) == len(b.walls)
    np.testing.assert_array_equal(a.array, b.array)


def test_wav_source_relative_to_scene_file(tmp_path, monkeypatch):
    sub = tmp_path / "scenes"
    sub.mkdir()
    t = np.arange(160) / 16000.0
    sf.write(sub / "chirp.wav", np.sin(2 * np.pi * 2000 * t) * np.hanning(160), 16000)
    path = write_scene(sub, {"source": {"signal": "wav", "file": "chirp.wav"}})
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    scene = load_scene(path)
    assert scene.source.file == (sub / "chirp.wav").resolve()
    sim = simulate(scene)
    assert sim.session.audio.shape == (int(np.ceil(0.3 * 16000)), 4)
    assert np.max(np.abs(sim.session.audio)) > 0


@pytest.mark.parametrize(
    ("change", "match"),
    [
        ("count = 8", r"array\.count: expected <= 1024"),
        ("reflection_order = 2", r"propagation\.reflection_order: expected <= 6"),
    ],
)
def test_limits_of_sizes(tmp_path, change, match):
    from nlosloc.sim.scene import builtin_scene_text

    text = builtin_scene_text("chamber")
    key, _ = change.split(" = ")
    text = text.replace(change, f"{key} = 100000000")
    f = tmp_path / "big.toml"
    f.write_text(text)
    with pytest.raises(SceneError, match=match):
        load_scene(f)


def test_wall_that_doubles_back_is_rejected(tmp_path):
    from nlosloc.sim.scene import builtin_scene_text

    text = builtin_scene_text("corridor").replace(
        "points = [[-0.5, 2.1], [5.9, 2.1], [5.9, 9.0]]",
        "points = [[-0.5, 2.1], [5.9, 2.1], [1.0, 2.1]]",
    )
    f = tmp_path / "back.toml"
    f.write_text(text)
    with pytest.raises(
        SceneError, match=r"walls\[1\]\.points: wall doubles back on itself at point 1"
    ):
        load_scene(f)
