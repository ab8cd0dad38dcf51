"""The public API: `import nlosloc`, Localizer.step, auditory models, configs, extras."""

import json
import subprocess
import sys
import textwrap

import numpy as np
import pytest

import nlosloc
from nlosloc.cli import main
from nlosloc.configfile import ConfigError
from nlosloc.errors import NlosError
from nlosloc.evaluate import errors_against_truth, read_result
from nlosloc.io import write_session
from nlosloc.localizer import LocalizeConfig, Localizer, localize, sensor_items
from nlosloc.observe import observe_session


def _run(code: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True, timeout=120
    )


def test_import_is_light_and_every_public_name_resolves():
    proc = _run(
        """
        import sys
        import nlosloc
        heavy = [m for m in ("scipy", "matplotlib", "nlosloc.localizer") if m in sys.modules]
        assert heavy == [], heavy
        for name in nlosloc.__all__:
            getattr(nlosloc, name)
        from nlosloc import Localizer, localize, read_session, simulate, load_scene
        assert callable(localize) and hasattr(Localizer, "step")
        print("ok")
        """
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "ok"
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        nlosloc.nope  # noqa: B018


def test_step_loop_is_localize(chamber_sim):
    sim = chamber_sim(6)
    obs = observe_session(sim.session)
    whole = localize(sim.session, observed=obs)
    loc = Localizer(sim.session)
    items = sensor_items(sim.session, obs)
    out = [loc.step(item) for item in items]
    sound = [r for r in out if r.kind != "camera"]
    assert [r.kind for r in out].count("camera") == sum(
        s.detections is not None for s in sim.session.scans
    )
    assert len(sound) == len(whole.events) == 3
    for a, b in zip(sound, whole.events, strict=True):
        assert (a.t, a.x, a.y) == (b.t, b.x, b.y)
    np.testing.assert_array_equal(loc.result().final_belief, whole.final_belief)
    # the items come in time order, a frame before an event at the same time
    times = [it.t for it in items]
    assert times == sorted(times)


def test_step_refuses_what_is_no_sensor_item(chamber_sim):
    sim = chamber_sim(6)
    loc = Localizer(sim.session)
    with pytest.raises(NlosError, match=r"step: expected a camera frame \(Scan\).*got tuple"):
        loc.step((0.1, 0, None))
    with pytest.raises(NlosError, match="model: expected an AuditoryModel, got str"):
        Localizer(sim.session, model="physics")


class _PointModel:
    """A model of one's own: a Gaussian about a point, counting the events it saw."""

    name = "point"

    def __init__(self, point, sigma=0.2):
        self.point, self.sigma = np.asarray(point, float), sigma

    def log_likelihood(self, obs, grid, state, belief):
        X, Y = np.meshgrid(grid.xs, grid.ys)
        d2 = (X - self.point[0]) ** 2 + (Y - self.point[1]) ** 2
        return -0.5 * d2 / self.sigma**2, (state or 0) + 1


def test_a_new_model_is_a_new_class(chamber_sim):
    sim = chamber_sim(6)
    model = _PointModel([1.0, 2.0])
    loc = Localizer(sim.session, LocalizeConfig(method="direct-only"), model=model)
    for item in sensor_items(sim.session, observe_session(sim.session), camera=False):
        r = loc.step(item)
    assert loc.model_state == 3  # its state went through every event and came back
    assert np.hypot(r.x - 1.0, r.y - 2.0) < 0.05


def test_physics_model_carries_one_weight_per_edge(chamber_sim):
    sim = chamber_sim(5)
    loc = Localizer(sim.session)
    for item in sensor_items(sim.session, observe_session(sim.session)):
        loc.step(item)
    edges = loc.model_state
    # the chamber's one occluding edge, seen from one side: one belief, its weight moved
    assert len(edges) == 1
    assert np.hypot(*(edges[0].point - [2.0, 0.5])) < 0.05
    assert 0.05 <= edges[0].corner_weight <= 0.95
    assert edges[0].corner_weight != 0.5


def test_config_toml_round_trip_and_errors(tmp_path):
    cfg = LocalizeConfig(method="paper", speed=0.2)
    f = tmp_path / "c.toml"
    f.write_text(cfg.to_toml())
    assert LocalizeConfig.from_toml(f) == cfg
    f.write_text("[physics]\nsigma_loss = 2.5\n[observe.frontend.arrivals]\nmax_arrivals = 4\n")
    got = LocalizeConfig.from_toml(f)
    assert got.physics.sigma_loss == 2.5
    assert got.observe.frontend.arrivals.max_arrivals == 4
    assert got.resolution == LocalizeConfig().resolution
    cases = {
        "resolutoin = 0.1": r"c.toml: resolutoin: unknown key",
        "[physics]\nsigma_loss = -1.0": r"c.toml: \[physics\]: sigma_loss: expected a finite num",
        "[observe.frontend.arrivals]\nmax_arrivals = 2.5": r"max_arrivals: expected an integer",
        "method = 'magic'": r"c.toml: \[top\]: method: expected one of physics",
        "speed = true": r"c.toml: speed: expected a number, got True",
        "physics = 3": r"c.toml: \[physics\]: expected a table",
        "[observe.frontend.events]\noctaves = [500.0, -1.0]": r"octaves: expected positive",
        "x = [": r"c.toml: malformed TOML",
        "[physics]\nmax_anchors = -2": r"c.toml: \[physics\]: max_anchors: expected a whole num",
        "[physics]\nunseen_wall = 0.0": r"c.toml: \[physics\]: unseen_wall: expected a finite",
    }
    for text, message in cases.items():
        f.write_text(text)
        with pytest.raises(ConfigError, match=message):
            LocalizeConfig.from_toml(f)


def _configs():
    from nlosloc.audio.config import ArrivalConfig, MultipathConfig
    from nlosloc.audio.events import EventConfig
    from nlosloc.audio.frontend import FrontEndConfig
    from nlosloc.filter.gridfilter import FilterConfig
    from nlosloc.likelihood.physics import PhysicsConfig
    from nlosloc.observe import ObserveConfig

    return (ArrivalConfig, MultipathConfig, EventConfig, FrontEndConfig, ObserveConfig) + (
        PhysicsConfig,
        FilterConfig,
        LocalizeConfig,
    )


@pytest.mark.parametrize("cls", _configs(), ids=lambda c: c.__name__)
def test_every_number_of_every_config_is_checked(cls):
    """Each numeric setting, set to NaN, is refused with an error that names it (a check
    dropped from a config's validation, or a new field left unchecked, fails here)."""
    import dataclasses

    from nlosloc.filter import FilterError

    default = cls()
    numbers = [
        f.name
        for f in dataclasses.fields(cls)
        if isinstance(getattr(default, f.name), int | float)
        and not isinstance(getattr(default, f.name), bool)
    ]
    assert numbers
    for name in numbers:
        with pytest.raises((ConfigError, NlosError, FilterError), match=name):
            dataclasses.replace(default, **{name: float("nan")})


def test_cli_config_evaluate_and_bad_input(chamber_sim, tmp_path, capsys):
    sim = chamber_sim(6)
    s = write_session(sim.session, tmp_path / "s")
    cfg = tmp_path / "c.toml"
    cfg.write_text('method = "direct-only"\n')
    out = tmp_path / "r.json"
    assert main(["localize", str(s), "--out", str(out), "--config", str(cfg)]) == 0
    res = json.loads(out.read_text())
    assert res["method"] == "direct-only"
    assert res["config"]["method"] == "direct-only"
    # a flag overrides the file
    assert (
        main(["localize", str(s), "--out", str(out), "--config", str(cfg), "--method", "physics"])
        == 0
    )
    assert json.loads(out.read_text())["method"] == "physics"
    capsys.readouterr()
    ev = tmp_path / "e.json"
    assert main(["evaluate", str(out), str(s), "--json", str(ev)]) == 0
    want = errors_against_truth(read_result(out), sim.session.truth)
    got = json.loads(ev.read_text())
    assert got["errors"] == pytest.approx(want)
    assert got["summary"]["median"] == pytest.approx(float(np.median(want)))
    statuses = [e["status"] for e in json.loads(out.read_text())["events"]]
    assert got["ok"] == [st == "ok" for st in statuses]
    assert "median" in capsys.readouterr().out
    bad = tmp_path / "bad.json"
    bad.write_text('{"format": "nlosloc-result/1", "events": [{"t": 1, "x": "a", "y": 0}]}')
    assert main(["evaluate", str(bad), str(s)]) == 2
    err = capsys.readouterr().err.strip()
    assert err == f"nlosloc: error: {bad}: events[0].x: expected a finite number, got 'a'"
    bad.write_text(
        '{"format": "nlosloc-result/1", "events": [{"t": 1, "x": 0, "y": 0, "status": "sure"}]}'
    )
    assert main(["evaluate", str(bad), str(s)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.endswith("events[0].status: expected ok, uncertain or abstain, got 'sure'")
    cfg.write_text("speed = -1.0\n")
    assert main(["localize", str(s), "--out", str(out), "--config", str(cfg)]) == 2
    assert "c.toml: [top]: resolution must be > 0 and speed >= 0" in capsys.readouterr().err


def test_core_runs_without_the_extras(chamber_sim, tmp_path):
    s = write_session(chamber_sim(6).session, tmp_path / "s")
    proc = _run(
        f"""
        import sys

        class Block:
            def find_spec(self, name, path=None, target=None):
                if name.partition(".")[0] in ("matplotlib", "distributed", "pyroomacoustics",
                                               "threadpoolctl"):
                    raise ModuleNotFoundError(f"No module named {{name!r}}", name=name)

        sys.meta_path.insert(0, Block())
        import nlosloc
        r = nlosloc.localize(nlosloc.read_session({str(s)!r}))
        assert len(r.events) == 3
        from nlosloc.cli import main
        code = main(["localize", {str(s)!r}, "--out", {str(tmp_path / "r.json")!r},
                     "--plot", {str(tmp_path / "f")!r}])
        sys.exit(10 + code)
        """
    )
    assert proc.returncode == 12, proc.stderr
    assert proc.stderr.strip().splitlines()[-1] == (
        "nlosloc: error: localize needs matplotlib, which is not installed: "
        "pip install 'nlosloc[plot]'"
    )


def test_the_docs_examples_run(tmp_path, monkeypatch, capsys):
    import re
    from pathlib import Path

    text = (Path(__file__).parents[1] / "docs" / "api.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, re.S)
    assert len(blocks) == 4
    monkeypatch.chdir(tmp_path)
    scope: dict = {}
    exec(blocks[0], scope)  # noqa: S102 - the worked example, as a reader would run it
    out = capsys.readouterr().out
    assert out.count(" nlos  (") == 3
    last = float(re.search(r"error after the last click: ([0-9.]+) m", out).group(1))
    assert last < 0.3
    assert read_result(tmp_path / "result.json")[-1].t == scope["result"].events[-1].t
    exec(blocks[2], scope)  # noqa: S102 - a model of one's own
    for item in sensor_items(scope["session"], scope["observations"]):
        r = scope["loc"].step(item)
    assert np.hypot(r.x - 2.0, r.y - 0.5) < 1.0  # near the edge, as the toy model says
    # real rigs in: a bag written as a robot's drivers write theirs
    from rigbag import rig_session, write_bag

    write_bag(rig_session(), tmp_path / "run1")
    exec(blocks[3], scope)  # noqa: S102
    assert scope["session"].audio.shape[1] == 4
    assert scope["report"].topics["audio"] == "/audio_raw"
    assert (tmp_path / "s1" / "session.toml").is_file()
