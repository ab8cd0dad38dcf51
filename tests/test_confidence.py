"""Issue 14: credible regions, the session checks and the per-event verdict.

The credible regions are checked against the Gaussian's closed forms and by
the probability integral transform (truths drawn from the belief fall in the
a region a share a of the time); the checks against inputs broken the way
real rigs break them (a camera-optical pose read as the robot's, yaw of the
wrong sign, two channels swapped, clocks apart); the verdict on the issue's
fault cases (no scans, a corner beyond the camera's range).
"""

import copy
import json

import numpy as np
import pytest

from nlosloc._toml import tomllib
from nlosloc.checks.channels import check_channel_order, gcc_tdoas, plane_wave_rms
from nlosloc.checks.clocks import check_clocks
from nlosloc.checks.scans import check_scans_against_poses, icp, relative_pose
from nlosloc.cli import main
from nlosloc.filter import Grid, credible_areas, credible_level, credible_region, sigma_radius
from nlosloc.io import write_session
from nlosloc.localizer import localize
from nlosloc.observe import observe_session
from nlosloc.sim.geometry import ray_cast
from nlosloc.sim.scene import builtin_scene_text, scene_from_dict
from nlosloc.sim.simulate import simulate
from nlosloc.verdict import Reason, Verdict, ray_hit
from simcache import simulated_copy


def _gaussian(s=0.3, res=0.02, centre=(2.0, 2.0)):
    g = Grid.covering(np.array([[0.0, 0.0], [4.0, 4.0]]), res, 0.0)
    X, Y = np.meshgrid(g.xs, g.ys)
    return g, np.exp(-((X - centre[0]) ** 2 + (Y - centre[1]) ** 2) / (2 * s * s))


# --- credible regions -------------------------------------------------------------------


def test_credible_areas_are_the_gaussian_discs():
    # the a HPD region of an isotropic Gaussian is the disc r^2 = -2 s^2 ln(1 - a)
    s = 0.3
    g, b = _gaussian(s)
    for a, area in zip((0.5, 0.9), credible_areas(b, g, (0.5, 0.9)), strict=True):
        assert area == pytest.approx(-2 * np.pi * s * s * np.log(1 - a), rel=0.03)
    assert credible_region(b, g, 0.9).sum() * g.resolution**2 == pytest.approx(
        credible_areas(b, g, (0.9,))[0]
    )


def test_credible_level_of_a_point_is_the_mass_inside_its_contour():
    # P(|x - mu| < r) = 1 - exp(-r^2 / 2 s^2)
    # (the centre and the points on cell centres: the level is of the point's cell)
    s = 0.3
    g, b = _gaussian(s, centre=(2.01, 2.01))
    for r in (0.1, 0.3, 0.6):
        want = 1 - np.exp(-(r**2) / (2 * s * s))
        assert credible_level(b, g, (2.01 + r, 2.01)) == pytest.approx(want, abs=0.01)
    assert credible_level(b, g, (9.0, 9.0)) == 1.0
    # a flat belief: every point's cell ties with all others, half the mass
    assert credible_level(np.ones_like(b), g, (1.0, 1.0)) == pytest.approx(0.5)


def test_truths_drawn_from_the_belief_cover_each_region_at_its_level():
    # the probability integral transform: levels of draws from the belief are uniform
    g, b = _gaussian(0.4)
    rng = np.random.default_rng(7)
    pts = rng.normal(2.0, 0.4, size=(1500, 2))
    lv = np.array([credible_level(b, g, p) for p in pts])
    for a in (0.25, 0.5, 0.9):
        assert np.mean(lv <= a) == pytest.approx(a, abs=0.04)


def test_sigma_radius_is_the_semi_major_axis():
    assert sigma_radius([[4.0, 0.0], [0.0, 1.0]]) == pytest.approx(2.0)
    c = np.array([[2.5, 1.5], [1.5, 2.5]])  # eigenvalues 4 and 1
    assert sigma_radius(c) == pytest.approx(2.0)


# --- the checks' parts --------------------------------------------------------------------


def test_relative_pose_by_hand():
    # b is 1 m ahead of a along a's heading (90 deg), turned by a further 30 deg
    T = relative_pose([1.0, 2.0, np.pi / 2], [1.0, 3.0, np.pi / 2 + np.pi / 6])
    assert T == pytest.approx([1.0, 0.0, np.pi / 6], abs=1e-12)


def test_icp_recovers_a_known_motion_in_a_room():
    # a 6 x 4 m room seen from two poses 0.3 m and 8 deg apart
    corners = np.array([[0, 0], [6, 0], [6, 4], [0, 4.0]])
    a, b = corners, np.roll(corners, -1, axis=0)
    ang = np.deg2rad(np.linspace(-43.5, 43.5, 160))
    pa, pb = np.array([2.0, 1.5, 0.3]), np.array([2.25, 1.65, 0.3 + np.deg2rad(8)])

    def pts(p):
        r = ray_cast(p[:2], ang + p[2], a, b)
        return np.column_stack([r * np.cos(ang), r * np.sin(ang)])

    want = relative_pose(pa, pb)
    T, err = icp(pts(pb), pts(pa), np.zeros(3))
    assert T[:2] == pytest.approx(want[:2], abs=0.01)
    assert T[2] == pytest.approx(want[2], abs=np.deg2rad(0.2))
    assert err < 0.02  # half the beam spacing at the far wall (0.55 deg at 4 m)


def test_gcc_tdoas_of_delayed_copies():
    # a band-limited click reaching 4 channels with known delays (samples, fractional)
    fs, n = 48000.0, 256
    rng = np.random.default_rng(1)
    f = np.fft.rfftfreq(n, 1 / fs)
    spec = np.fft.rfft(rng.normal(size=n)) * ((f > 300) & (f < 8000))
    delays = np.array([0.0, 2.25, -1.5, 4.75])
    x = np.column_stack([np.fft.irfft(spec * np.exp(-2j * np.pi * f * d / fs), n) for d in delays])
    tau = gcc_tdoas(x, fs, 8 / fs, band=(300, 8000))
    for i in range(4):
        for j in range(4):
            assert tau[i, j] * fs == pytest.approx(delays[j] - delays[i], abs=0.1)


def test_plane_wave_misfit_is_zero_for_a_plane_wave_and_not_when_swapped():
    pos = np.array([[0.1 * np.cos(t), 0.1 * np.sin(t), 0.0] for t in np.arange(6) * np.pi / 3])
    s = np.array([np.cos(0.4), np.sin(0.4), 0.0]) / 343.0
    t = pos @ s
    tau = t[None, :] - t[:, None]
    assert plane_wave_rms(tau, pos) < 1e-12
    perm = np.array([1, 0, 2, 3, 4, 5])
    assert plane_wave_rms(tau[np.ix_(perm, perm)], pos) > 20e-6  # about 1 sample at 48 kHz


# --- the checks on whole sessions ---------------------------------------------------------


@pytest.mark.parametrize("spec", ["corridor", "chamber", "los"])
def test_the_built_in_sessions_pass_every_check(spec):
    from nlosloc.checks import check_session

    s = simulated_copy(spec).session
    assert check_session(s, [o.analysis for o in observe_session(s)]) == []


def _optical(session):
    """Poses of a visual SLAM's camera-optical frame read naively as the robot's.

    The optical frame has z forward, x right, y down: a planar robot moves in
    its z and x; reading (x, y, yaw about z) takes x = -y_robot, y = -height and
    the roll for yaw.
    """
    s = copy.deepcopy(session)
    p = session.poses
    s.poses = np.column_stack([p[:, 0], -p[:, 2], np.full(len(p), -1.0), np.zeros(len(p))])
    s.poses[:, 1] = -p[:, 2]
    return s


def test_optical_frame_poses_contradict_the_scans():
    s = _optical(simulated_copy("corridor").session)
    (f,) = check_scans_against_poses(s)
    assert f.code == "poses-contradict-scans"
    assert f.sure
    assert "poses.csv" in f.message


def _turning_corridor():
    d = tomllib.loads(builtin_scene_text("corridor"))
    d["robot"] = {"waypoints": [[0.5, 1.0], [7.0, 1.0], [7.0, 6.0]], "speed": 1.0, "start": 0.5}
    d["target"]["position"] = [7.0, 8.5]
    return simulate(scene_from_dict(d, "turning.toml")).session


def _rotated(session, angle):
    """The session in a map frame turned by ``angle`` rad (the map frame is arbitrary)."""
    s = copy.deepcopy(session)
    c, n = np.cos(angle), np.sin(angle)
    x, y = session.poses[:, 1], session.poses[:, 2]
    s.poses[:, 1], s.poses[:, 2] = c * x - n * y, n * x + c * y
    s.poses[:, 3] = session.poses[:, 3] + angle
    return s


def test_a_yaw_of_the_wrong_sign_is_named():
    # (the corridor turned by 40 deg in the map: a yaw of 0, unchanged by its sign, is rare)
    s = _rotated(_turning_corridor(), np.deg2rad(40.0))
    assert check_scans_against_poses(s) == []
    s.poses = s.poses * [1, 1, 1, -1]
    (f,) = check_scans_against_poses(s)
    assert f.code == "yaw-convention"


def test_swapped_channels_are_named():
    s = simulated_copy("chamber").session
    an = [o.analysis for o in observe_session(s)]
    s.audio = s.audio[:, [0, 3, 2, 1, *range(4, s.audio.shape[1])]]
    (f,) = check_channel_order(s, an)
    assert f.code == "channel-order"
    assert "channels 1 and 3" in f.message


def test_audio_on_another_clock_is_an_error():
    s = simulated_copy("los").session
    assert check_clocks(s) == []
    s.start_time += 100.0
    (f,) = check_clocks(s)
    assert f.code == "clock-mismatch"
    assert f.sure


def test_audio_late_against_the_camera_is_named():
    # a walk past a target in view: its bearing in the robot frame turns by ~5 deg/s, and
    # the first arrivals follow the camera's detections only on one clock
    from nlosloc.checks.clocks import check_audio_clock

    d = tomllib.loads(builtin_scene_text("los"))
    d["robot"] = {"waypoints": [[-1.0, -1.0], [2.0, -1.0]], "speed": 0.8, "start": 0.0}
    d["target"]["position"] = [4.0, 0.5]
    d["target"]["times"] = [0.5, 1.3, 2.1, 2.9, 3.7]
    d["simulation"]["duration"] = 4.5
    s = simulate(scene_from_dict(d, "walkby.toml")).session
    assert check_audio_clock(s, [o.analysis for o in observe_session(s)]) == []
    s.start_time += 0.6  # the audio recorder's clock 0.6 s ahead
    (f,) = check_audio_clock(s, [o.analysis for o in observe_session(s)])
    assert f.code == "clock-mismatch"
    lag = float(f.message.split("moved by ")[1].split(" s")[0])
    assert lag == pytest.approx(-0.6, abs=0.15)


# --- the verdict --------------------------------------------------------------------------


def test_verdict_status_follows_its_reasons():
    assert Verdict.of([]).status == "ok"
    assert Verdict.of([Reason("multimodal", "x")]).status == "uncertain"
    v = Verdict.of([Reason("multimodal", "x"), Reason("no-scan", "y", True)])
    assert v.status == "abstain"
    assert v.line().startswith("abstain: multimodal (x); no-scan")


def test_ray_hit_counts_either_face():
    class W:
        p0, p1 = np.array([3.0, -1.0]), np.array([3.0, 1.0])

    assert ray_hit([0.0, 0.0], 0.0, [W()]) == pytest.approx(3.0)
    assert ray_hit([5.0, 0.0], np.pi, [W()]) == pytest.approx(2.0)
    assert ray_hit([0.0, 0.0], np.pi / 2, [W()]) == np.inf


def test_line_of_sight_events_are_ok():
    res = localize(simulated_copy("los").session)
    assert [e.verdict.status for e in res.events] == ["ok"] * len(res.events)
    for e in res.events:
        assert e.evidence["first_arrival"]["path"] == "direct"
        assert e.sigma < 0.2
        assert e.credible[0.5] < e.credible[0.9] < 0.5


def test_no_depth_scans_abstains():
    s = simulated_copy("corridor").session
    s.scans = []
    res = localize(s)
    assert res.events
    for e in res.events:
        assert e.verdict.status == "abstain"
        assert "no-scan" in [r.code for r in e.verdict.reasons]


def test_a_corner_beyond_the_cameras_range_abstains():
    # the corridor's straight arm 12 m longer: the robot, static 12 m from the corner, sees
    # the side walls to 6 m and nothing down the corridor
    d = tomllib.loads(builtin_scene_text("corridor"))
    d["walls"][0]["points"] = [[-12.5, -0.1], [8.1, -0.1], [8.1, 9.0]]
    d["walls"][1]["points"] = [[-12.5, 2.1], [5.9, 2.1], [5.9, 9.0]]
    d["robot"] = {"pose": [-6.0, 1.0, 0.0]}
    res = localize(simulate(scene_from_dict(d, "hallway.toml")).session)
    assert res.findings == []
    assert res.events
    for e in res.events:
        assert e.verdict.status == "abstain"
        assert "edge-beyond-range" in [r.code for r in e.verdict.reasons]


def test_optical_frame_poses_abstain_and_the_cli_stops(tmp_path, capsys):
    s = _optical(simulated_copy("corridor").session)
    res = localize(s)
    assert all(e.verdict.status == "abstain" for e in res.events)
    write_session(s, tmp_path / "s")
    out = tmp_path / "r.json"
    assert main(["localize", str(tmp_path / "s"), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("nlosloc: error:")
    assert "poses.csv" in err[-1]
    data = json.loads(out.read_text())  # written before the error: nothing lost
    assert data["warnings"][0]["code"] == "poses-contradict-scans"
    assert data["status"]["abstain"] == len(data["events"])


def test_result_json_carries_the_verdict_and_strict_exits_2(tmp_path, capsys):
    write_session(simulated_copy("corridor").session, tmp_path / "s")
    out = tmp_path / "r.json"
    assert main(["localize", str(tmp_path / "s"), "--out", str(out)]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    data = json.loads(out.read_text())
    events = data["events"]
    assert sum(data["status"].values()) == len(events)
    for e in events:
        assert e["status"] in ("ok", "uncertain", "abstain")
        assert [c["level"] for c in e["credible"]] == [0.5, 0.9]
        assert e["sigma_m"] > 0
        assert "evidence" in e
    not_ok = [e for e in events if e["status"] != "ok"]
    assert len([ln for ln in err if ln.startswith("nlosloc: warning: event")]) == len(not_ok)
    if not_ok:
        assert main(["localize", str(tmp_path / "s"), "--out", str(out), "--strict"]) == 2


# --- the likelihood's outlier component and the repeat discount ---------------------------


def test_the_outlier_component_holds_its_share_of_the_integral():
    from nlosloc.localizer import robust_log_likelihood

    x = np.linspace(-5, 5, 201)
    ll = np.tile(-0.5 * (x / 0.2) ** 2, (50, 1)) + 3.0
    for w in (0.05, 0.2):
        L = np.exp(robust_log_likelihood(ll, w))
        # (1 - w) L / mean(L) + w: its mean is 1, the floor w of it
        assert L.mean() == pytest.approx(1.0, rel=1e-9)
        assert L.min() == pytest.approx(w, rel=1e-6)
    assert robust_log_likelihood(ll, 0.0, 0.5) == pytest.approx(0.5 * (ll - ll.max()))


class _GaussianInX:
    """An auditory model of one's own: every event says x ~ N(2, 0.3^2)."""

    name = "gaussian"

    def log_likelihood(self, obs, grid, state, belief):
        X = np.broadcast_to(grid.xs[None, :], grid.shape)
        return -0.5 * ((X - 2.0) / 0.3) ** 2, state


@pytest.mark.parametrize("discount", [0.0, 1.0])
def test_repeated_events_from_one_place_are_discounted(discount):
    from nlosloc.localizer import LocalizeConfig, Localizer

    s = simulated_copy("chamber").session  # a static robot: every click from one place
    obs = observe_session(s)
    cfg = LocalizeConfig(speed=0.0, repeat_discount=discount, outlier=0.0)
    loc = Localizer(s, cfg, model=_GaussianInX())
    for o in obs:
        loc.step(o)
    b = loc.filter.belief
    px = b.sum(axis=0) / b.sum()
    var = px @ (loc.grid.xs - px @ loc.grid.xs) ** 2
    # N events weigh sum_k k^-discount: the variance is 0.3^2 over that
    total = sum(k**-discount for k in range(1, len(obs) + 1))
    assert var == pytest.approx(0.09 / total, rel=0.03)


# --- the grid grows about the edge the sound came round -----------------------------------


def test_the_grid_grows_to_hold_a_target_beyond_the_margin():
    # the corridor's target 4.4 m up the other arm: beyond what the robot saw plus the 4 m
    # margin at the first clicks (y <= 6.1 m)
    from nlosloc.localizer import LocalizeConfig

    d = tomllib.loads(builtin_scene_text("corridor"))
    d["target"]["position"] = [7.4, 6.5]
    s = simulate(scene_from_dict(d, "far.toml")).session
    held = {}
    for reach in (0.0, 6.0):
        grids = []
        cfg = LocalizeConfig(edge_reach=reach)
        localize(s, cfg, on_event=lambda e, b, g, o=grids: o.append(g))
        held[reach] = [bool(g.contains(np.array([[7.4, 6.5]]))[0]) for g in grids]
    assert not held[0.0][0]
    assert all(held[6.0])
