"""Our image sources and renderer against pyroomacoustics' ISM in convex 2-D rooms."""

import json

import numpy as np
import pytest

from nlosloc.bench.crosscheck import crosscheck_ism, match_arrivals, rir_arrivals
from nlosloc.sim.geometry import GeometryError
from nlosloc.sim.propagation.render import RenderConfig, render_impulse

pytest.importorskip("pyroomacoustics")

DT_TOL = 0.1  # samples
DB_TOL = 0.5  # dB

CASES = [
    ("shoebox", 2, None, None),
    ("shoebox", 3, None, None),
    ("shoebox", 3, (4.9, 3.6), (0.7, 0.5)),
    ("polygon", 2, None, None),
    ("polygon", 3, None, None),
    ("polygon", 3, (5.5, 1.0), (1.0, 3.2)),
    ("polygon", 3, (6.2, 2.6), (0.6, 3.5)),
]


@pytest.mark.parametrize(("room", "order", "source", "receiver"), CASES)
def test_paths_and_rirs_agree_with_pyroomacoustics(room, order, source, receiver):
    r = crosscheck_ism(room, order=order, source=source, receiver=receiver)
    # every arrival has exactly one partner, in the same order
    assert r["n_ours"] == r["n_pra"] == r["n_matched"]
    assert r["n_unmatched_ours"] == 0
    assert r["n_unmatched_pra"] == 0
    assert sum(r[f"n_matched_order{k}"] for k in range(order + 1)) == r["n_matched"]
    assert r["paths_max_dt_samples"] <= DT_TOL
    assert r["paths_max_dlevel_db"] <= DB_TOL
    # the rendered responses, read independently of either renderer
    assert r["n_rir_compared"] >= r["n_matched"] // 3
    for who in ("rir", "rir_ours", "rir_pra"):
        assert r[f"{who}_max_dt_samples"] <= DT_TOL, who
        assert r[f"{who}_max_dlevel_db"] <= DB_TOL, who


@pytest.mark.parametrize(("order", "count"), [(1, 5), (2, 13), (3, 25)])
def test_shoebox_counts_are_the_lattice(order, count):
    # a rectangle has 2 k^2 + 2 k + 1 image sources up to order k, all visible
    r = crosscheck_ism("shoebox", order=order)
    assert r["n_ours"] == r["n_pra"] == count


def test_other_rate_speed_and_reflection_are_passed_through():
    r = crosscheck_ism("polygon", order=2, fs=44100, c=340.0, reflection=0.95)
    assert r["n_unmatched_ours"] == r["n_unmatched_pra"] == 0
    assert r["paths_max_dt_samples"] <= DT_TOL
    assert r["paths_max_dlevel_db"] <= DB_TOL
    assert r["rir_max_dt_samples"] <= DT_TOL
    assert r["rir_max_dlevel_db"] <= DB_TOL


def test_result_is_json_serialisable():
    r = crosscheck_ism("polygon", order=1)
    assert json.loads(json.dumps(r)) == r
    assert all(isinstance(v, int | float | str | list) for v in r.values())


@pytest.mark.parametrize("frac", [0.0, 0.13, 0.5, 0.77])
def test_rir_arrivals_reads_a_single_impulse(frac):
    fs = 48000.0
    delay = (400 + frac) / fs
    n0, taps = render_impulse(delay, 0.3, fs, RenderConfig())
    t, a = rir_arrivals(taps, n0, [delay], fs)
    assert t[0] == pytest.approx(400 + frac, abs=1e-3)
    assert 20 * np.log10(a[0] / 0.3) == pytest.approx(0.0, abs=0.01)


def test_match_leaves_extra_shifted_and_wrong_order_arrivals_unmatched():
    d_a = np.array([10.0, 20.0, 30.0, 40.0])
    o_a = np.array([0, 1, 1, 2])
    d_b = np.array([30.05, 10.01, 21.0, 40.0, 50.0])
    o_b = np.array([1, 0, 1, 1, 2])
    pairs = match_arrivals(d_a, d_b, o_a, o_b, tol=0.5)
    # 20 vs 21 is beyond tol; 40 is order 2 in a but order 1 in b; 50 has no partner
    assert sorted(map(tuple, pairs.tolist())) == [(0, 1), (2, 0)]


@pytest.mark.parametrize(
    ("kwargs", "exc", "match"),
    [
        ({"room": "L-shape"}, ValueError, "room: expected 'shoebox' or 'polygon'"),
        ({"order": -1}, ValueError, "order: expected an integer >= 0"),
        ({"order": 2.0}, ValueError, "order: expected an integer >= 0"),
        ({"fs": 44100.5}, ValueError, "fs: expected a positive whole number"),
        ({"reflection": 0.0}, ValueError, r"reflection: expected a value in \(0, 1\]"),
        ({"repeat": 0}, ValueError, "repeat: expected an integer >= 1"),
        ({"source": (9.0, 1.0)}, GeometryError, "source: expected one point inside the room"),
        ({"receiver": (1.0, np.nan)}, GeometryError, "receiver: expected finite"),
    ],
)
def test_bad_input_is_rejected(kwargs, exc, match):
    with pytest.raises(exc, match=match):
        crosscheck_ism(**kwargs)


def test_path_through_a_concave_corner():
    # source (1, 1) and receiver (2, 2) lie on the diagonal through the corner (0, 0): the
    # order-2 corner path reflects at the corner itself (it was once dropped)
    r = crosscheck_ism("shoebox", order=3, source=(1.0, 1.0), receiver=(2.0, 2.0))
    assert r["n_unmatched_pra"] == 0
    assert r["n_unmatched_ours"] == 0
    assert r["n_matched"] == 25
    assert r["paths_max_dt_samples"] <= 0.1
    assert r["paths_max_dlevel_db"] <= 0.5
