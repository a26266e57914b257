"""Published figures the tables set beside posefix's own, labelled with their source.

MPJPE in mm at 80 / 320 / 560 / 720 / 880 / 1000 ms on Human3.6M, protocol ``h36m22@25fps`` (Setting-B,
256 windows per action), from the DePOSit paper's appendix table (per action) and averaged here over the
11 test actions this data covers; on CMU (``cmu-literature``) PGBIG's per-action table in code units.
Figures marked oracle are the best of 5 samples, chosen with the truth.
"""

from __future__ import annotations

import numpy as np

HORIZONS = (80, 320, 560, 720, 880, 1000)
SOURCE = "DePOSit (ICRA 2023), appendix"

# Zero-Velocity per action (the protocol's fidelity check: the same windows give the same numbers).
ZERO_VELOCITY = {
    "walking": (33.9, 109.8, 145.9, 154.4, 150.7, 140.2), "eating": (16.5, 55.3, 81.3, 94.4, 100.7, 102.1),
    "smoking": (17.3, 57.1, 80.3, 91.4, 98.1, 101.1), "discussion": (24.5, 76.8, 108.7, 123.5, 131.5, 135.3),
    "directions": (18.8, 64.4, 91.6, 103.8, 114.9, 121.1), "greeting": (30.8, 97.3, 130.6, 144.8, 156.3, 160.5),
    "phoning": (19.9, 66.8, 96.5, 111.0, 121.6, 127.5), "posing": (24.7, 87.2, 132.4, 157.9, 179.8, 195.0),
    "purchases": (27.0, 80.6, 112.1, 127.2, 139.7, 148.0), "sitting": (17.0, 56.0, 85.2, 101.0, 114.4, 122.7),
    "sittingdown": (24.5, 74.8, 111.0, 129.6, 144.4, 155.1), "takingphoto": (17.0, 57.2, 88.4, 105.2, 118.3, 127.2),
    "waiting": (21.8, 72.4, 104.6, 117.1, 125.8, 130.3), "walkingdog": (37.0, 99.6, 126.7, 140.9, 154.9, 160.8),
    "walkingtogether": (26.5, 85.9, 116.5, 121.8, 123.1, 122.7),
}

# Averaged over the 11 actions with both sub-actions (eating ... walkingtogether), as the paper's rows.
ELEVEN_ACTIONS = {
    "HRI": (10.5, 46.2, 75.2, 89.2, 101.5, 109.4),
    "PGBIG": (10.4, 45.8, 74.4, 88.4, 100.1, 107.4),
    "DePOSit TCD oracle best-of-5": (9.9, 47.5, 70.9, 80.8, 91.1, 100.1),
}


# PGBIG on the CMU literature protocol (cmu-literature; code units, 38 joints), per action at
# 80 / 160 / 320 / 400 / 560 / 1000 ms, from its paper's CMU table.
CMU_HORIZONS = (80, 160, 320, 400, 560, 1000)
CMU_PGBIG = {
    "basketball": (9.5, 17.5, 35.3, 44.2, 59.4, 84.1), "jumping": (13.9, 27.8, 55.8, 69.0, 91.7, 125.6),
    "soccer": (11.1, 20.6, 39.5, 48.7, 65.4, 99.9), "walking": (6.2, 10.3, 16.8, 19.8, 25.1, 33.9),
    "washwindow": (4.6, 9.2, 20.9, 27.3, 39.7, 65.7), "running": (12.7, 23.2, 38.3, 42.2, 45.0, 51.7),
}


def published_rows(protocol: str, actions) -> list[tuple[str, str, dict[int, float]]]:
    """(label, kind, {ms: mm}) rows for ``protocol`` averaged over ``actions``; none where nothing is published."""
    actions = list(actions)
    if protocol == "cmu-literature":
        if not all(a in CMU_PGBIG for a in actions):
            return []
        mean = np.mean([CMU_PGBIG[a] for a in actions], axis=0)
        return [(f"published: PGBIG (its paper's CMU table, {len(actions)} actions)", "published", dict(zip(CMU_HORIZONS, mean)))]
    if protocol != "h36m22@25fps":
        return []
    zero = np.mean([ZERO_VELOCITY[a] for a in actions], axis=0)
    rows = [(f"published: zero-velocity ({SOURCE}, {len(actions)} actions)", "published", dict(zip(HORIZONS, zero)))]
    if sorted(actions) == sorted(a for a in ZERO_VELOCITY if a not in ("discussion", "directions", "sittingdown", "waiting")):
        for name, values in ELEVEN_ACTIONS.items():
            kind = "published oracle best-of-5" if "oracle" in name else "published"
            rows.append((f"published: {name} ({SOURCE}, 11 actions)", kind, dict(zip(HORIZONS, values))))
    return rows


# r-ADE (mm) on Human3.6M Setting-C (h36m17@25fps) with 10 / 20 / 30 / 40% of joints missing at random, from the
# seed paper's repair table: its figures are the best of 5 samples (an oracle), MT-GCN's deterministic.
REPAIR_PATTERNS = ("random-joints-0.1", "random-joints-0.2", "random-joints-0.3", "random-joints-0.4")
H36M17_REPAIR = {
    "DePOSit oracle best-of-5": (2.2, 2.3, 2.6, 2.9),
    "MT-GCN": (8.6, 13.7, 18.7, 24.5),
}


def published_repair_rows(protocol: str) -> list[tuple[str, str, dict[str, float]]]:
    """(label, kind, {pattern: r-ADE mm}) rows for ``protocol``; none where nothing is published."""
    if protocol != "h36m17@25fps":
        return []
    return [(f"published: {name} (DePOSit, ICRA 2023)", "published oracle best-of-5" if "oracle" in name else "published",
             dict(zip(REPAIR_PATTERNS, values))) for name, values in H36M17_REPAIR.items()]


# SmoothNet (Zeng et al., ECCV 2022), Human3.6M, on the estimates of the FCN 3D pose estimator: MPJPE (mm) and
# acceleration error (mm per frame squared) before and after smoothing, on the 50 fps videos (set beside rows read at
# 50 fps: an acceleration per frame squared at 25 fps is four times the same motion's at 50). Real estimator noise,
# not the benchmark's ``estimator`` corruption: a reference for scale, not a like-for-like row.
SMOOTHNET_H36M_FCN = {
    "FCN estimates (input)": {"MPJPE": 54.55, "acceleration error": 19.17},
    "SmoothNet on FCN": {"MPJPE": 52.72, "acceleration error": 1.03},
}


def published_denoise_rows(protocol: str) -> list[tuple[str, dict[str, float]]]:
    """(label, {metric: value}) published denoising rows for ``protocol``'s estimator pattern; none elsewhere."""
    if protocol != "h36m17@25fps":
        return []
    return [(f"published: {name} (SmoothNet, 50 fps, other noise)", values)
            for name, values in SMOOTHNET_H36M_FCN.items()]
