"""Events tied to the perceived map: association, LOS/NLOS, diffraction loss, `inspect`."""

import dataclasses
import json

import numpy as np
import pytest

from nlosloc.cli import main
from nlosloc.io import write_session
from nlosloc.observe import observe_session
from simcache import simulated_copy as _sim

EDGE = np.array([2.0, 0.5])


@pytest.fixture(scope="module")
def chamber_observations():
    out = {}
    for k in range(1, 10):
        sim = _sim(f"chamber:{k}")
        out[k] = (sim, observe_session(sim.session))
    return out


@pytest.mark.slow
def test_los_nlos_decision_on_the_chamber(chamber_observations):
    verdicts = [
        (o.kind == ("los" if k == 1 else "nlos"))
        for k, (_, obs) in chamber_observations.items()
        for o in obs
    ]
    assert len(verdicts) == 27
    assert np.mean(verdicts) >= 0.95


def test_diffraction_point_is_the_edge(chamber_observations):
    for k, (_, obs) in chamber_observations.items():
        if k == 1:
            continue
        for o in obs:
            assert o.diffraction.matched
            assert np.hypot(*(o.diffraction.point - EDGE)) < 0.05


def test_reflection_point_on_the_reflecting_wall(chamber_observations):
    """The strongest later arrival is the reflection off y = 2.5: its point within 10 cm."""
    for _, (sim, obs) in chamber_observations.items():
        for o, rec in zip(obs, sim.events, strict=True):
            truth = [p for p in rec.centre_paths if p.kind == "reflection" and len(p.faces) == 1]
            later = o.analysis.strongest_later()
            i = o.analysis.arrivals.index(later) - 1
            r = o.reflections[i]
            assert r.matched
            assert r.point[1] == pytest.approx(2.5, abs=0.03)
            assert np.hypot(*(r.point - truth[0].points[1])) < 0.10
            # the wall's orientation: horizontal
            assert min(r.wall_orientation, np.pi - r.wall_orientation) < np.deg2rad(2)


def test_diffraction_loss_grows_into_the_shadow(chamber_observations):
    """Mean L_d over mild NLOS positions (2-4) is below that over severe ones (7-9)."""
    mean = {
        k: np.mean([o.loss_db for o in obs])
        for k, (_, obs) in chamber_observations.items()
        if k > 1
    }
    assert np.mean([mean[k] for k in (2, 3, 4)]) < np.mean([mean[k] for k in (7, 8, 9)])


def test_no_scans_means_no_invented_points():
    sim = _sim("chamber:5")
    session = dataclasses.replace(sim.session, scans=[])
    obs = observe_session(session)
    assert len(obs) == 3
    for o in obs:
        assert not o.diffraction.matched
        assert o.diffraction.point is None
        assert "no edges" in o.diffraction.reason
        assert all(not r.matched and r.point is None for r in o.reflections)
        # without geometry the published test alone decides
        assert o.kind == "nlos"


def test_los_scene_is_seen_by_the_camera():
    obs = observe_session(_sim("los").session)
    assert [o.kind for o in obs] == ["los"] * 3
    assert all("camera sees" in " ".join(o.reasons) for o in obs)


@pytest.mark.slow
def test_inspect_command_writes_figures_and_json(tmp_path):
    sim = _sim("chamber:6")
    write_session(sim.session, tmp_path / "s")
    argv = ["inspect", str(tmp_path / "s"), "--out", str(tmp_path / "fig")]
    assert main([*argv, "--json", str(tmp_path / "r.json")]) == 0
    figs = sorted((tmp_path / "fig").glob("event-*.png"))
    assert len(figs) == 3
    import matplotlib.image as mpimg

    img = mpimg.imread(figs[0])
    assert img.shape == (650, 2000, 4)  # signals, direction map and plan, 20 x 6.5 in at 100 dpi
    assert img[..., :3].std() > 0.05
    data = json.loads((tmp_path / "r.json").read_text())
    assert [e["kind"] for e in data["events"]] == ["nlos"] * 3
    assert np.hypot(*(np.array(data["events"][0]["diffraction_point"]) - EDGE)) < 0.05


def test_inspect_bad_session_exits_2(tmp_path, capsys):
    assert main(["inspect", str(tmp_path / "nothing")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert "no such session folder" in err[0]


def test_event_outside_the_pose_span_is_a_clear_error(tmp_path, capsys):
    """A time outside what poses.csv covers is an error, not an extrapolation."""
    sim = _sim("chamber:5")
    s = sim.session
    s.poses = s.poses[s.poses[:, 0] <= 0.6]  # the poses stop before the second click
    s.scans = [sc for sc in s.scans if sc.t <= 0.6]
    write_session(s, tmp_path / "s")
    assert main(["inspect", str(tmp_path / "s")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert "poses.csv" in err[0]
    assert "outside the pose span" in err[0]


def test_each_event_knows_only_the_map_seen_so_far():
    """The moving robot's map grows: an event holds what the scans up to it hold occupied."""
    from nlosloc.perception import OccupancyGrid

    session = _sim("corridor").session
    occupancy = OccupancyGrid(resolution=0.05)
    obs = observe_session(session, occupancy=occupancy)
    counts = [len(o.occupied) for o in obs]
    full = len(occupancy.occupied_points(0.7))
    assert counts[0] > 0
    assert counts[0] < counts[-1] <= full
    # the far end of the x arm, walked toward later, is not yet occupied at the first event
    far = lambda pts: int(np.sum(pts[:, 0] > 7.5))  # noqa: E731
    assert far(obs[0].occupied) < far(occupancy.occupied_points(0.7))


def test_frames_without_depth_are_not_mapped_but_localize_runs():
    """A session may hold frames with detections and no depth profile (``ranges: []``)."""
    from nlosloc.localizer import localize

    session = _sim("chamber:5").session
    full = observe_session(session)
    for s in session.scans[1::2]:
        s.ranges = np.array([])
    half = observe_session(session)
    assert [o.kind for o in half] == [o.kind for o in full]
    res = localize(session)
    assert len(res.events) == len(full)
    assert all(np.isfinite([e.x, e.y]).all() for e in res.events)


def test_los_decision_uses_only_frames_up_to_the_event():
    """A detection along the first arrival 0.29 s after the event does not make it LOS; 0.2 s
    before, it does (issue 13, section 7)."""
    session = _sim("chamber:5").session
    first = observe_session(session)[0]
    assert first.kind == "nlos"
    t = first.t
    az = first.analysis.first.azimuth_map - session.pose_at(t)[2]  # robot frame
    spot = 2.0 * np.array([[np.cos(az), np.sin(az)]])
    for lag, kind in ((0.29, "nlos"), (-0.2, "los")):
        s = dataclasses.replace(session)
        s.scans = [dataclasses.replace(sc) for sc in session.scans]
        k = int(np.argmin([abs(sc.t - (t + lag)) for sc in s.scans]))
        assert abs(s.scans[k].t - (t + lag)) < 0.06
        s.scans[k].detections = spot
        assert observe_session(s)[0].kind == kind, lag
