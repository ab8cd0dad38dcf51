"""Summaries, tables and plots of the benchmark suites (:mod:`nlosloc.bench.suites`).

Everything here is a pure function of the case results that
:func:`nlosloc.bench.suites.run_case` returns, so a summary can be recomputed from
a saved JSON file.
"""

from __future__ import annotations

import numpy as np

from nlosloc.bench.arrivals import summarize_paths
from nlosloc.io.files import atomic_write


def event_stages() -> tuple[str, ...]:
    """The stages timed per sound event, in pipeline order (:mod:`nlosloc.timing`)."""
    return (
        "event detection",
        "beamforming",
        "joint fit",
        "arrival extraction",
        "perception",
        "auditory likelihood",
        "filter",
        "verdict",
        "checks",
    )


def frame_stages() -> tuple[str, ...]:
    """The stages timed per camera frame (the map is updated with every frame's scan)."""
    return ("camera predict", "camera likelihood", "camera update", "mapping")


def split_stages(seconds: dict, events: int, frames: int) -> tuple[dict, dict]:
    """Stage seconds -> (ms per sound event, ms per camera frame), each stage where it belongs."""
    fs = frame_stages()
    ev, fr = max(events, 1), max(frames, 1)
    per_event = {k: 1e3 * v / ev for k, v in seconds.items() if k not in fs}
    per_frame = {k: 1e3 * v / fr for k, v in seconds.items() if k in fs}
    return per_event, per_frame


def _stats(errors) -> dict:
    """Median, mean and 90th percentile of finite errors, m, and their count."""
    e = np.asarray([x for x in errors if np.isfinite(x)], float)
    if len(e) == 0:
        return {"n": 0, "median_m": float("nan"), "mean_m": float("nan"), "p90_m": float("nan")}
    return {
        "n": int(len(e)),
        "median_m": float(np.median(e)),
        "mean_m": float(np.mean(e)),
        "p90_m": float(np.percentile(e, 90)),
    }


def _fraction(flags) -> float:
    """Fraction of True among the flags that are not None (NaN when none is known)."""
    known = [f for f in flags if f is not None]
    return float(np.mean(known)) if known else float("nan")


def _binned(rows, key: str, edges) -> list[dict]:
    """Median error per bin of ``key`` (NLOS angle or SNR)."""
    out = []
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        e = [r["error_m"] for r in rows if lo <= r[key] < hi and np.isfinite(r["error_m"])]
        out.append(
            {
                "lo": lo,
                "hi": hi,
                "n": len(e),
                "median_m": float(np.median(e)) if e else float("nan"),
            }
        )
    return out


def _mass_outside(results, method: str) -> dict:
    """Median (and mean) share of the belief outside the room after the first and the last event.

    Over the cases whose events carry ``mass_outside`` (the room's outline known);
    NaN without any.
    """
    first, last = [], []
    for r in results:
        v = [e.get("mass_outside") for e in r["events"] if e["method"] == method]
        v = [x for x in v if x is not None]
        if v:
            first.append(v[0])
            last.append(v[-1])
    nan = float("nan")
    return {
        "n": len(first),
        "first_median": float(np.median(first)) if first else nan,
        "first_mean": float(np.mean(first)) if first else nan,
        "last_median": float(np.median(last)) if last else nan,
        "last_mean": float(np.mean(last)) if last else nan,
    }


def _last_click(results, method: str) -> list[float]:
    """Per case, the error of the method's last event (the estimate after the last click)."""
    out = []
    for r in results:
        rows = [e for e in r["events"] if e["method"] == method]
        if rows:
            out.append(rows[-1]["error_m"])
    return out


def summarize(
    results: list[dict],
    angle_bins=(-90.0, 0.0, 20.0, 40.0, 60.0, 90.0),
    snr_bins=(0.0, 15.0, 20.0, 25.0, 30.0, 60.0),
    view_bins=(1, 2, 3, 4, 1000),
) -> dict:
    """Accuracy per suite and method, decisions, direction finding and time per stage.

    Parameters
    ----------
    results : list of dict
        What :func:`nlosloc.bench.suites.run_case` returned for each case.
    angle_bins, snr_bins : sequences of float
        Bin edges of the NLOS angle (deg) and first-arrival SNR (dB).
    view_bins : sequence of int
        Bin edges of the number of viewpoints the clicks so far were heard from.

    Returns
    -------
    dict
        ``suites``: per suite, ``methods`` (error statistics per event and after the
        last click, misses and gross errors, error against NLOS angle and SNR),
        ``decisions`` (LOS/NLOS accuracy), ``doa`` (RMS errors beside the CRB) and
        ``cases``; ``timing``: per method, mean seconds per stage per event and
        per camera frame.
    """
    suites: dict = {}
    for r in results:
        suites.setdefault(r["case"]["suite"], []).append(r)
    out = {"suites": {}, "timing": _timing(results)}
    for name, rs in suites.items():
        methods = sorted({m for r in rs for m in r["timing"]}, key=_method_order)
        per = {}
        for m in methods:
            rows = [e for r in rs for e in r["events"] if e["method"] == m]
            clicks = sum(r["clicks"] for r in rs)
            found = {
                (i, e["click"]) for i, r in enumerate(rs) for e in r["events"] if e["method"] == m
            }
            found = {x for x in found if x[1] is not None}
            nlos = [e for e in rows if e["truth_los"] is False]
            per[m] = {
                **_stats([e["error_m"] for e in rows]),
                "nlos": _stats([e["error_m"] for e in nlos]),
                "los": _stats([e["error_m"] for e in rows if e["truth_los"]]),
                "last_click": _stats(_last_click(rs, m)),
                "clicks": clicks,
                "missed_clicks": clicks - len(found),
                "crashed_cases": sum("error" in r["timing"].get(m, {}) for r in rs),
                "outside_fraction": _fraction([e.get("outside") for e in rows]),
                "mass_outside": _mass_outside(rs, m),
                "gross_fraction": float(np.mean([e["error_m"] > 1.0 for e in rows]))
                if rows
                else float("nan"),
                "by_nlos_angle": _binned(
                    [e for e in rows if np.isfinite(e["nlos_angle_deg"])],
                    "nlos_angle_deg",
                    angle_bins,
                ),
                "by_snr": _binned(
                    [e for e in rows if np.isfinite(e["snr_db"])], "snr_db", snr_bins
                ),
                "by_viewpoints": _binned(
                    [e for e in rows if e.get("viewpoints")], "viewpoints", view_bins
                ),
                "confidence": confidence(rows),
            }
        ref = [e for r in rs for e in r["events"] if e["method"] == methods[0]]
        judged = [e for e in ref if e["truth_los"] is not None]
        out["suites"][name] = {
            "cases": len(rs),
            "methods": per,
            "decisions": {
                "n": len(judged),
                "accuracy": float(np.mean([(e["kind"] == "los") == e["truth_los"] for e in judged]))
                if judged
                else float("nan"),
            },
            "doa": _doa([d for r in rs for d in r["doa"]]),
            "arrivals": summarize_paths([a for r in rs for a in r.get("arrivals", [])]),
        }
    return out


def confidence(rows: list[dict], levels=(0.5, 0.9)) -> dict:
    """How far the events' reported uncertainty can be trusted (issue 14).

    Parameters
    ----------
    rows : list of dict
        Event rows of :func:`nlosloc.bench.suites.run_case` (``level``: the
        truth's HPD level in the posterior; ``sigma_m``; ``status``; ``error_m``).
    levels : sequence of float
        Credible levels whose coverage is reported.

    Returns
    -------
    dict
        ``coverage``: per level, the share of events whose truth lies in the
        region (``level <= a``); ``status``: the share of each status;
        ``ok_beyond_3sigma``: the share of all events that are ``ok`` with an
        error above 3 sigma; ``ok_error``: error statistics of the ``ok`` events;
        ``levels``: the truth levels, sorted (the calibration curve).
    """
    lv = np.array([e.get("level", np.nan) for e in rows], dtype=float)
    lv = lv[np.isfinite(lv)]
    ok = [e for e in rows if e.get("status") == "ok" and np.isfinite(e["error_m"])]
    n = len(rows)
    return {
        "n": int(len(lv)),
        "coverage": {
            f"{a:g}": float(np.mean(lv <= a)) if len(lv) else float("nan") for a in levels
        },
        "status": {
            st: (sum(e.get("status") == st for e in rows) / n if n else float("nan"))
            for st in ("ok", "uncertain", "abstain")
        },
        "ok_beyond_3sigma": (
            sum(e["error_m"] > 3 * e["sigma_m"] for e in ok) / n if n else float("nan")
        ),
        "ok_error": _stats([e["error_m"] for e in ok]),
        "error_by_status": {
            st: _stats([e["error_m"] for e in rows if e.get("status") == st])
            for st in ("ok", "uncertain", "abstain")
        },
        "levels": np.sort(lv).tolist(),
    }


def confidence_rows(summary: dict, method: str = "physics") -> list[tuple]:
    """One row per suite: coverage of the 50 % and 90 % regions, statuses, ok beyond 3 sigma."""
    rows = []
    for name, s in summary["suites"].items():
        v = s["methods"].get(method)
        if v is None or "confidence" not in v:
            continue
        c = v["confidence"]
        rows.append(
            (
                name,
                str(c["n"]),
                _fmt(100 * c["coverage"].get("0.5", float("nan")), 0),
                _fmt(100 * c["coverage"].get("0.9", float("nan")), 0),
                _fmt(100 * c["status"]["ok"], 0),
                _fmt(100 * c["status"]["uncertain"], 0),
                _fmt(100 * c["status"]["abstain"], 0),
                _fmt(100 * c["ok_beyond_3sigma"], 1),
                _fmt(c["ok_error"]["median_m"]),
                _fmt(c["ok_error"]["p90_m"]),
                _fmt(c["error_by_status"]["uncertain"]["median_m"]),
                _fmt(c["error_by_status"]["abstain"]["median_m"]),
            )
        )
    return rows


CONFIDENCE_COLUMNS = (
    "suite",
    "events",
    "truth in 50 % region (%)",
    "truth in 90 % region (%)",
    "ok (%)",
    "uncertain (%)",
    "abstain (%)",
    "ok and error > 3 sigma (% of events)",
    "ok: median (m)",
    "ok: p90 (m)",
    "uncertain: median (m)",
    "abstain: median (m)",
)


def _method_order(m: str) -> int:
    order = ("physics", "paper", "direct-only", "visual-only")
    return order.index(m) if m in order else len(order)


def _doa(rows: list[dict]) -> list[dict]:
    """RMS direction error per arrival rank and finder, with the median CRB (deg)."""
    out = []
    for j in (1, 2):
        sel = [d for d in rows if d["arrival"] == j]
        if not sel:
            continue
        entry = {
            "arrival": j,
            "n": len(sel),
            "crb_deg": float(np.median([d["crb_deg"] for d in sel])),
        }
        for key in sorted(k for k in sel[0] if k.endswith("_deg") and k != "crb_deg"):
            e = np.array([d[key] for d in sel], float)
            entry[key.removesuffix("_deg") + "_rms_deg"] = float(np.sqrt(np.mean(e**2)))
        out.append(entry)
    return out


def _timing(results: list[dict]) -> dict:
    """Mean seconds per stage, per sound event and per camera frame, for each method."""
    acc: dict = {}
    for r in results:
        for m, t in r["timing"].items():
            if "error" in t:
                continue
            a = acc.setdefault(m, {"events": 0, "frames": 0, "total_s": 0.0, "stages": {}})
            a["events"] += t["events"]
            a["frames"] += t["frames"]
            a["total_s"] += t["total_s"]
            for k, v in t["stages"].items():
                a["stages"][k] = a["stages"].get(k, 0.0) + v["seconds"]
    out = {}
    for m, a in acc.items():
        per_event, per_frame = split_stages(a["stages"], a["events"], a["frames"])
        out[m] = {
            "events": a["events"],
            "frames": a["frames"],
            "per_event_ms": per_event,
            "per_frame_ms": per_frame,
            "total_s": a["total_s"],
        }
    return out


def _fmt(x, digits: int = 2) -> str:
    return "–" if x is None or not np.isfinite(x) else f"{x:.{digits}f}"


def accuracy_rows(summary: dict) -> list[tuple]:
    """One row per (suite, method): the table's cells as strings."""
    rows = []
    for name, s in summary["suites"].items():
        for m, v in s["methods"].items():
            rows.append(
                (
                    name,
                    m,
                    str(v["n"]),
                    _fmt(v["median_m"]),
                    _fmt(v["mean_m"]),
                    _fmt(v["p90_m"]),
                    _fmt(v["last_click"]["median_m"]),
                    f"{v['missed_clicks']}/{v['clicks']}",
                    str(v.get("crashed_cases", 0)),
                    _fmt(100 * v["gross_fraction"], 0),
                    _fmt(100 * v.get("outside_fraction", float("nan")), 0),
                    _fmt(100 * s["decisions"]["accuracy"], 0),
                )
            )
    return rows


ACCURACY_COLUMNS = (
    "suite",
    "method",
    "events",
    "median (m)",
    "mean (m)",
    "p90 (m)",
    "after last click, median (m)",
    "missed clicks",
    "crashed cases",
    "> 1 m (%)",
    "outside the room (%)",
    "LOS/NLOS right (%)",
)


def arrival_rows(summary: dict) -> list[tuple]:
    """One row per (suite, path group): arrivals found and their errors against the true paths."""
    rows = []
    for name, s in summary["suites"].items():
        for group, a in s.get("arrivals", {}).items():
            rows.append(
                (
                    name,
                    group,
                    f"{a['found']}/{a['n']}",
                    f"{a.get('found_within_10db', a['found'])}/{a.get('n_within_10db', a['n'])}",
                    _fmt(a["onset_bias_ms"], 3),
                    _fmt(a["onset_spread_ms"], 3),
                    _fmt(a["dt_error_ms"], 3),
                    _fmt(a.get("dt_rms_ms", float("nan")), 3),
                    _fmt(a["direction_error_deg"], 1),
                    _fmt(a.get("direction_rms_deg", float("nan")), 1),
                    _fmt(a.get("level_error_db", float("nan")), 1),
                    _fmt(a.get("level_p90_db", float("nan")), 1),
                )
            )
    return rows


ARRIVAL_COLUMNS = (
    "suite",
    "true paths",
    "found",
    "found (within 10 dB of the first)",
    "onset bias (ms)",
    "onset spread (ms)",
    "|Δt error| median (ms)",
    "Δt RMS (ms)",
    "|direction error| median (deg)",
    "direction RMS (deg)",
    "|L_d error| median (dB)",
    "|L_d error| p90 (dB)",
)


def case_rows(results: list[dict], suites=("fullwave", "pra-reverb")) -> tuple[tuple, list]:
    """Columns and one row per case of ``suites``: median error of each method, or its crash."""
    rs = [r for r in results if r["case"]["suite"] in suites]
    methods = sorted({m for r in rs for m in r["timing"]}, key=_method_order)
    rows = []
    for r in rs:
        cells = []
        for m in methods:
            t = r["timing"].get(m, {})
            e = [x["error_m"] for x in r["events"] if x["method"] == m]
            cells.append("crashed" if "error" in t else _fmt(_stats(e)["median_m"]))
        label = r["case"]["name"].split("/")[-1]
        rows.append((r["case"]["suite"], label, str(r["clicks"]), *cells))
    return ("suite", "case", "clicks", *(f"{m} median (m)" for m in methods)), rows


def variation_rows(results: list[dict], suites=("sources", "arrays")) -> tuple[tuple, list]:
    """Columns and one row per variation (source, array, rate, channels) of ``suites``.

    Each row: the median error per sound event of every method over the cases
    of that variation, and the clicks missed by the first method.
    """
    rs = [r for r in results if r["case"]["suite"] in suites]
    methods = sorted({m for r in rs for m in r["timing"]}, key=_method_order)
    groups = _variations(rs)
    rows = []
    for (suite, label), g in groups.items():
        cells = []
        for m in methods:
            e = [x["error_m"] for r in g for x in r["events"] if x["method"] == m]
            cells.append(_fmt(_stats(e)["median_m"]))
        clicks = sum(r["clicks"] for r in g)
        got = {
            (i, x["click"])
            for i, r in enumerate(g)
            for x in r["events"]
            if x["method"] == methods[0]
        }
        missed = clicks - len({x for x in got if x[1] is not None})
        rows.append((suite, label, str(len(g)), f"{missed}/{clicks}", *cells))
    cols = ("suite", "variation", "cases", "missed clicks", *(f"{m} median (m)" for m in methods))
    return cols, rows


def _variations(results: list[dict]) -> dict[tuple, list[dict]]:
    """Results grouped by (suite, variation label: source, array, rate, channels)."""
    groups: dict[tuple, list[dict]] = {}
    for r in results:
        c = r["case"]
        rate = c.get("sample_rate")
        label = " ".join(
            x
            for x in (
                c.get("source") or "clicker",
                c.get("array") or "",
                f"{rate / 1000:g} kHz" if rate else "",
                "MEMS" if c.get("mems") else "",
            )
            if x
        )
        groups.setdefault((c["suite"], label), []).append(r)
    return groups


def variation_arrival_rows(results: list[dict], suites=("sources", "arrays")) -> list[tuple]:
    """:func:`arrival_rows` per variation of ``suites`` (per source, per array)."""
    groups = _variations([r for r in results if r["case"]["suite"] in suites])
    summary = {
        "suites": {
            f"{suite} / {label}": {
                "arrivals": summarize_paths([a for r in g for a in r.get("arrivals", [])])
            }
            for (suite, label), g in groups.items()
        }
    }
    return arrival_rows(summary)


def doa_rows(summary: dict) -> list[tuple]:
    """One row per (suite, arrival rank): RMS error of each direction finder and the CRB."""
    rows = []
    for name, s in summary["suites"].items():
        for d in s["doa"]:
            rows.append(
                (
                    name,
                    str(d["arrival"]),
                    str(d["n"]),
                    _fmt(d.get("ours_rms_deg")),
                    _fmt(d.get("pra-SRP_rms_deg")),
                    _fmt(d.get("pra-NormMUSIC_rms_deg")),
                    _fmt(d["crb_deg"], 3),
                )
            )
    return rows


DOA_COLUMNS = (
    "suite",
    "arrival",
    "n",
    "ours RMS (deg)",
    "pra SRP RMS (deg)",
    "pra NormMUSIC RMS (deg)",
    "CRB median (deg)",
)


def timing_rows(summary: dict) -> list[tuple]:
    """One row per method: ms per event per stage, and per camera frame."""
    stages = event_stages()
    rows = []
    for m, t in sorted(summary["timing"].items(), key=lambda kv: _method_order(kv[0])):
        pe = t["per_event_ms"]
        rows.append(
            (
                m,
                *(_fmt(pe.get(k, 0.0), 1) for k in stages),
                _fmt(sum(pe.values()), 1),
                _fmt(sum(t["per_frame_ms"].values()), 2),
            )
        )
    return rows


TIMING_COLUMNS = ("method", *event_stages(), "all (ms/event)", "camera + map (ms/frame)")


def markdown_table(columns, rows) -> str:
    """A GitHub Markdown table."""
    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def _save(fig, path):
    """Lay out, write and close a figure; returns its path."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    atomic_write(path, lambda p: fig.savefig(p, dpi=110))
    plt.close(fig)
    return path


def plot_suites(results: list[dict], summary: dict, out_dir) -> list:
    """Error CDF per method (one panel per suite), error against NLOS angle, time per stage.

    Returns the paths written.
    """
    from pathlib import Path

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    names = list(summary["suites"])
    fig, axes = plt.subplots(1, len(names), figsize=(4 * len(names), 3.6), squeeze=False)
    for ax, name in zip(axes[0], names, strict=True):
        for m in summary["suites"][name]["methods"]:
            e = np.sort(
                [
                    x["error_m"]
                    for r in results
                    if r["case"]["suite"] == name
                    for x in r["events"]
                    if x["method"] == m and np.isfinite(x["error_m"])
                ]
            )
            if len(e):
                ax.step(e, np.arange(1, len(e) + 1) / len(e), where="post", label=m)
        ax.set_xscale("log")
        ax.set_xlim(0.01, 10)
        ax.set_title(name)
        ax.set_xlabel("error per event (m)")
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("fraction of events")
    axes[0][-1].legend(fontsize=8)
    written.append(_save(fig, out_dir / "error_cdf.png"))

    fig, ax = plt.subplots(figsize=(6, 4))
    methods = sorted(
        {m for s in summary["suites"].values() for m in s["methods"]}, key=_method_order
    )
    for m in methods:
        pts = [
            (x["nlos_angle_deg"], x["error_m"])
            for r in results
            for x in r["events"]
            if x["method"] == m and np.isfinite(x["nlos_angle_deg"]) and np.isfinite(x["error_m"])
        ]
        if pts:
            a, e = np.array(pts).T
            ax.scatter(a, e, s=8, alpha=0.5, label=m)
    ax.set_yscale("log")
    ax.set_xlabel("NLOS angle (deg; negative: in view)")
    ax.set_ylabel("error per event (m)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    written.append(_save(fig, out_dir / "error_vs_nlos_angle.png"))

    fig, ax = plt.subplots(figsize=(7, 3.6))
    timing = summary["timing"]
    ms = [m for m in methods if m in timing]
    stages = sorted({k for m in ms for k in timing[m]["per_event_ms"]})
    bottom = np.zeros(len(ms))
    for k in stages:
        v = np.array([timing[m]["per_event_ms"].get(k, 0.0) for m in ms])
        ax.bar(ms, v, bottom=bottom, label=k)
        bottom += v
    ax.axhline(30.0, color="k", ls="--", lw=1)
    ax.set_ylabel("ms per sound event")
    ax.legend(fontsize=8)
    written.append(_save(fig, out_dir / "time_per_stage.png"))
    written.append(plot_calibration(summary, out_dir / "calibration.png"))
    return written


def plot_calibration(summary: dict, path, method: str = "physics"):
    """The calibration curve per suite: the share of events whose truth lies in the a region.

    A calibrated belief follows the diagonal; below it, overconfident. The grey
    band is the issue's tolerance (10 points).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.2, 4.6))
    a = np.linspace(0, 1, 101)
    ax.fill_between(a, a - 0.1, a + 0.1, color="0.85", label="+-10 points")
    ax.plot(a, a, color="k", lw=1)
    for name, s in summary["suites"].items():
        c = s["methods"].get(method, {}).get("confidence")
        if not c or not c["levels"]:
            continue
        lv = np.asarray(c["levels"])
        ax.plot(a, [np.mean(lv <= x) for x in a], lw=1.4, label=f"{name} ({len(lv)})")
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1)
    ax.set_xlabel("credible level a (HPD region of the belief)")
    ax.set_ylabel("share of events with the truth inside")
    ax.set_title(f"calibration ({method})")
    ax.legend(fontsize=7, loc="lower right")
    ax.grid(alpha=0.3)
    return _save(fig, path)
