#!/usr/bin/env python3
"""Steel floor against the clean lab (docs/long_runs.md): per clip, the heading RMSE of every sensored segment and
of the pelvis from `kinetrack evaluate body --json`, the pelvis' orientation error over time from `--series`
(1-s windows: the largest window RMS), and the engine's magnetic-disturbance report from `process`'s summary.json.
Reads the files eval/long_run.sh steel wrote. Only the Python standard library.

usage: steel_floor_report.py RUN_DIR CLIP [CLIP ...]
"""
import csv
import json
import math
import sys

SENSORED = ["Pelvis", "T8", "Head", "RightShoulder", "RightUpperArm", "RightForeArm", "RightHand", "LeftShoulder",
            "LeftUpperArm", "LeftForeArm", "LeftHand", "RightUpperLeg", "RightLowerLeg", "RightFoot", "LeftUpperLeg",
            "LeftLowerLeg", "LeftFoot"]


def heading(metrics_path, key="orientation_heading_rmse_deg"):
    """Per segment heading RMSE (deg); key orientation_heading_from_start_rmse_deg: less the body's start offset."""
    with open(metrics_path) as f:
        j = json.load(f)
    return {s["name"]: s.get(key) if s.get(key) is not None else float("nan") for s in j["segments"]}


def start_offset(metrics_path):
    with open(metrics_path) as f:
        v = json.load(f)["summary"].get("start_heading_offset_deg")
    return float("nan") if v is None else v


def pelvis_windows(series_path, window_s=1.0):
    worst, t_worst = 0.0, 0.0
    with open(series_path, newline="") as f:
        r = csv.reader(f)
        h = next(r)
        col = h.index("Pelvis_deg")
        acc, n, t0 = 0.0, 0, None
        for row in r:
            t, e = float(row[0]), float(row[col])
            if t0 is None:
                t0 = t
            if t - t0 >= window_s:
                if n and math.sqrt(acc / n) > worst:
                    worst, t_worst = math.sqrt(acc / n), t0
                acc, n, t0 = 0.0, 0, t
            if math.isfinite(e):
                acc += e * e
                n += 1
    return worst, t_worst


def main():
    if len(sys.argv) < 3:
        sys.exit(__doc__)
    d = sys.argv[1]
    for clip in sys.argv[2:]:
        print(f"== {clip}")
        hs, hl = heading(f"{d}/steel_{clip}_metrics.json"), heading(f"{d}/lab_{clip}_metrics.json")
        key0 = "orientation_heading_from_start_rmse_deg"
        h0s, h0l = heading(f"{d}/steel_{clip}_metrics.json", key0), heading(f"{d}/lab_{clip}_metrics.json", key0)
        ws, ts = pelvis_windows(f"{d}/steel_{clip}_series.csv")
        wl, tl = pelvis_windows(f"{d}/lab_{clip}_series.csv")
        with open(f"{d}/steel_{clip}_out/summary.json") as f:
            summ = json.load(f)
        dist = {s["site"]: (s["mag_disturbed_frames"], len(s["mag_disturbed_periods"])) for s in summ["sensors"]}
        frames = summ["frames"]
        print(f"{'segment':>14} {'steel hdg RMSE':>14} {'lab hdg RMSE':>12} {'disturbed frames':>17} "
              f"{'steel / lab from start':>23}")
        for seg in SENSORED:
            fr, per = dist.get(seg, (0, 0))
            print(f"{seg:>14} {hs.get(seg, float('nan')):12.2f} d {hl.get(seg, float('nan')):10.2f} d "
                  f"{fr:8d} ({per} periods) {h0s.get(seg, float('nan')):10.2f} / {h0l.get(seg, float('nan')):.2f} d")
        worst_s = max(hs[s] for s in SENSORED if s in hs)
        mean_s = sum(hs[s] for s in SENSORED if s in hs) / len(SENSORED)
        mean_l = sum(hl[s] for s in SENSORED if s in hl) / len(SENSORED)
        print(f"  sensored heading RMSE: steel mean {mean_s:.2f} max {worst_s:.2f} deg; lab mean {mean_l:.2f} deg")
        m0s = sum(h0s[s] for s in SENSORED if s in h0s) / len(SENSORED)
        m0l = sum(h0l[s] for s in SENSORED if s in h0l) / len(SENSORED)
        print(f"  from the start (the body's start heading offset removed: steel "
              f"{start_offset(f'{d}/steel_{clip}_metrics.json'):+.2f}, lab {start_offset(f'{d}/lab_{clip}_metrics.json'):+.2f} "
              f"deg): pelvis steel {h0s.get('Pelvis', float('nan')):.2f} / lab {h0l.get('Pelvis', float('nan')):.2f}, "
              f"sensored mean steel {m0s:.2f} / lab {m0l:.2f} deg")
        print(f"  pelvis orientation error, worst 1-s RMS: steel {ws:.2f} deg at {ts:.1f} s, lab {wl:.2f} deg at "
              f"{tl:.1f} s; calibration {summ['calibration'].get('quality', '?')}, {frames} frames")
        print(f"  warnings: {summ.get('warnings', [])}")


if __name__ == "__main__":
    main()
