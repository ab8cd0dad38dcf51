"""The localizer end to end: result format, accuracy on the chamber, the CLI."""

import json

import numpy as np
import pytest

from nlosloc.cli import main
from nlosloc.evaluate import errors_against_truth
from nlosloc.io import write_session
from nlosloc.localizer import LocalizeConfig, localize
from nlosloc.sim.scene import load_scene
from nlosloc.sim.simulate import simulate
from simcache import simulated_copy as _sim


@pytest.fixture(scope="module")
def chamber_errors():
    """Error after each click, per chamber position and method (the scene's own seed)."""
    out = {}
    for k in range(1, 10):
        sim = _sim(f"chamber:{k}")
        tr = sim.session.truth
        for method in ("physics", "paper"):
            res = localize(sim.session, LocalizeConfig(method=method))
            assert [round(e.t, 2) for e in res.events] == [0.31, 0.91, 1.51]
            out[k, method] = errors_against_truth(res.events, tr)
            out[k, method + "-kinds"] = [e.kind for e in res.events]
    return out


@pytest.mark.slow
def test_chamber_decisions(chamber_errors):
    for k in range(1, 10):
        assert chamber_errors[k, "physics-kinds"] == (["los"] * 3 if k == 1 else ["nlos"] * 3)


def test_los_position_within_10_cm(chamber_errors):
    assert chamber_errors[1, "physics"][-1] <= 0.10
    assert chamber_errors[1, "paper"][-1] <= 0.10


def test_nlos_median_after_three_clicks(chamber_errors):
    """Issue 4: median over the NLOS positions <= 0.15 m (physics), <= 0.5 m (paper)."""
    physics = np.median([chamber_errors[k, "physics"][-1] for k in range(2, 10)])
    paper = np.median([chamber_errors[k, "paper"][-1] for k in range(2, 10)])
    print(f"NLOS median after 3 clicks: physics {physics:.3f} m, paper {paper:.3f} m")
    assert physics <= 0.15
    assert paper <= 0.5
    assert physics < paper


def test_result_file_follows_the_spec(tmp_path):
    sim = _sim("chamber:4")
    write_session(sim.session, tmp_path / "s")
    out = tmp_path / "r.json"
    assert (
        main(
            [
                "localize",
                str(tmp_path / "s"),
                "--out",
                str(out),
                "--belief",
                str(tmp_path / "b.npz"),
                "--plot",
                str(tmp_path / "fig"),
            ]
        )
        == 0
    )
    data = json.loads(out.read_text())
    assert data["format"] == "nlosloc-result/1"
    ev = data["events"]
    assert len(ev) == 3
    assert [e["t"] for e in ev] == sorted(e["t"] for e in ev)
    for e in ev:
        assert e["kind"] in ("los", "nlos")
        cov = np.array(e["cov"])
        assert cov.shape == (2, 2)
        assert np.allclose(cov, cov.T)
        assert np.all(np.linalg.eigvalsh(cov) > 0)
        assert np.isfinite(e["x"]) and np.isfinite(e["y"])  # noqa: PT018
    beliefs = np.load(tmp_path / "b.npz")
    assert beliefs["posteriors"].shape[0] == 3
    assert np.allclose(beliefs["final"].sum(), 1.0)
    figs = {p.name for p in (tmp_path / "fig").glob("*.png")}
    assert {"final.png", "likelihood-00.png", "update-02.png"} <= figs


def test_localize_bad_input_exits_2(tmp_path, capsys):
    assert main(["localize", str(tmp_path / "missing"), "--out", str(tmp_path / "r.json")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert err[0].startswith("nlosloc: error:")


@pytest.mark.parametrize("k", [1, 4, 7])
def test_a_1_khz_pulse_band_limited_to_3_khz(k):
    """Not our clicker: a 2-cycle 1 kHz Gabor pulse (energy below ~2.5 kHz)."""
    import dataclasses

    from nlosloc.sim.scene import SourceConfig

    scene = load_scene(f"chamber:{k}")
    scene = dataclasses.replace(
        scene, source=SourceConfig(signal="gabor", frequency=1000.0, cycles=2.0, level=1.0)
    )
    sim = simulate(scene)
    res = localize(sim.session, LocalizeConfig(method="physics"))
    assert [e.kind for e in res.events] == ["los" if k == 1 else "nlos"] * 3
    assert errors_against_truth(res.events, sim.session.truth)[-1] <= 0.3


def test_baselines_run_in_the_same_filter():
    # direct-only takes the diffracted first arrival for the direct sound: it points at the
    # edge, not behind it; visual-only never hears, so without a detection it cannot find an
    # NLOS target; physics does, on the same session
    import numpy as np

    from nlosloc.evaluate import errors_against_truth
    from nlosloc.localizer import LocalizeConfig, localize

    sim = _sim("chamber:6")
    err = {}
    for m in ("physics", "direct-only", "visual-only"):
        res = localize(sim.session, LocalizeConfig(method=m))
        assert res.to_json()["method"] == m
        err[m] = errors_against_truth(res.events, sim.session.truth)[-1]
        if m == "direct-only":
            e = res.events[-1]
            origin = e.observation.origin
            bearing = np.arctan2(e.y - origin[1], e.x - origin[0])
            first = e.observation.analysis.first.azimuth_map
            assert abs(np.angle(np.exp(1j * (bearing - first)))) < np.deg2rad(3.0)
    assert err["physics"] <= 0.15
    assert err["direct-only"] > 0.5
    assert err["visual-only"] > 0.5


@pytest.mark.slow
def test_grid_grows_with_the_map_seen_so_far():
    # the walking robot sees more of the corridor as it goes: the grid (what was seen so far
    # plus the margin) grows, and the kept fields all come back on the final grid
    from nlosloc.localizer import LocalizeConfig, localize, session_grid

    sim = _sim("corridor")
    cfg = LocalizeConfig(method="paper")
    res = localize(sim.session, cfg, keep_beliefs=True)
    full = session_grid(sim.session, cfg)
    assert res.grid.shape == full.shape
    assert res.grid.extent == pytest.approx(full.extent)
    for e in res.events:
        assert e.posterior.shape == e.prior.shape == e.log_likelihood.shape == res.grid.shape
        assert e.posterior.sum() == pytest.approx(1.0)
    # at the first click the robot had seen less: a smaller grid then, grown since
    plain = localize(sim.session, cfg)
    sizes = [e.grid.size for e in plain.events]
    assert sizes[0] < sizes[-1] <= plain.grid.size
    assert sizes == sorted(sizes)


def test_regrid_gives_new_ground_the_typical_belief():
    import numpy as np

    from nlosloc.filter import Grid, GridFilter

    small = Grid.covering((0.0, 1.0, 0.0, 1.0), 0.1, 0.0)
    big = Grid.covering((0.0, 2.0, 0.0, 1.0), 0.1, 0.0)
    prior = np.ones(small.shape)
    prior[5, 5] = 101.0  # one supported cell; the rest alike
    f = GridFilter(small, prior=prior)
    f.regrid(big, new_cells="typical")
    b = f.belief
    assert b.sum() == pytest.approx(1.0)
    # the new half holds the old cells' median density, not a floor
    assert b[0, 15] == pytest.approx(b[0, 0])
    assert b[5, 5] == pytest.approx(101.0 * b[0, 0])
    f2 = GridFilter(small, prior=prior)
    f2.regrid(big)
    assert f2.belief[0, 15] < 1e-5 * f2.belief[0, 0]  # the floor


def test_corner_weight_follows_the_evidence_and_stays_open():
    import numpy as np

    from nlosloc.likelihood.models import PhysicsModel

    model = PhysicsModel()
    prior = np.zeros((4, 4))
    prior[1, 1] = 1.0
    w = model.corner_weight
    same = {"thin": np.full((4, 4), 0.5), "corner": np.full((4, 4), 0.5)}
    assert w(0.3, same, prior) == pytest.approx(0.3)
    # where the belief is, the corner explains the event 4 times better: odds x 4
    better = {"thin": np.full((4, 4), 0.2), "corner": np.full((4, 4), 0.8)}
    assert w(0.5, better, prior) == pytest.approx(0.8, abs=1e-3)
    # the belief sits where a corner would leave no room for the target: down to the floor
    none = {"thin": np.full((4, 4), 1.0), "corner": np.zeros((4, 4))}
    assert w(0.5, none, prior) == pytest.approx(0.05)
    assert w(0.5, {"thin": none["corner"], "corner": none["thin"]}, prior) == 0.95


def test_what_the_session_saw_is_the_scans_hits_in_the_map_frame():
    """The grid covers the robot's path and the scans' hits (``seen_points``): worked by
    hand for a robot at (1, 2) facing +y (yaw pi / 2), three beams at -0.5, 0 and 0.5 rad
    of ranges 2, 3 and none, and a second pose later."""
    from types import SimpleNamespace

    from nlosloc.io import Scan
    from nlosloc.localizer import seen_points

    poses = np.array([[0.0, 1.0, 2.0, np.pi / 2], [1.0, 1.5, 2.0, np.pi / 2]])
    scan = Scan(0.5, -0.5, 0.5, np.array([2.0, 3.0, np.nan]), None)
    session = SimpleNamespace(
        poses=poses,
        scans=[scan],
        pose_at=lambda t: np.array([1.0 + 0.5 * t, 2.0, np.pi / 2]),
        sensor_pose=lambda s: np.array([1.0 + 0.5 * s.t, 2.0, np.pi / 2]),
    )
    seen = seen_points(session)
    assert [t for t, _ in seen] == [0.0, 0.5, 1.0]
    np.testing.assert_allclose(seen[0][1], [[1.0, 2.0]])
    np.testing.assert_allclose(seen[2][1], [[1.5, 2.0]])
    # at t = 0.5 the robot is at (1.25, 2); beam -0.5 rad points at pi / 2 - 0.5 in the map
    a = np.pi / 2 - 0.5
    np.testing.assert_allclose(
        seen[1][1], [[1.25 + 2 * np.cos(a), 2 + 2 * np.sin(a)], [1.25, 5.0]], atol=1e-12
    )
