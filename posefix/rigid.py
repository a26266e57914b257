"""Rigid lengths: joint pairs whose distance never changes (the bones, and joints on one rigid
body such as the thorax and both shoulders), joints that stay at a fixed distance from a fixed
point of the body frame (root-relative data keeps the hips still, so each knee moves on a
sphere around its hip), and a projection that moves repaired joints back onto those lengths
while the joints that were seen stay where they were seen.

A denoiser that fills joints one coordinate at a time lets bones stretch by a few millimetres;
projecting onto the lengths removes that error without another network pass.
"""

from __future__ import annotations

import warnings
from functools import cached_property

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

# Gauss-Seidel sweeps of the projection: the constraints conflict a little (bones and spheres), so it keeps creeping
# for hundreds of sweeps; 30 is what the shipped models were trained and measured with.
SWEEPS = 30


class RigidLengths(BaseModel):
    model_config = ConfigDict(extra="forbid")

    pairs: list[tuple[int, int]] = Field(description="joint pairs at a fixed distance in the training data")
    lengths_mm: list[float] = Field(description="that distance for each pair, mm")
    sphere_joints: list[int] = Field(default_factory=list, description="joints at a fixed distance from a fixed point")
    sphere_centres_mm: list[tuple[float, float, float]] = Field(default_factory=list, description="that point, mm")
    sphere_radii_mm: list[float] = Field(default_factory=list, description="that distance, mm")

    @model_validator(mode="after")
    def _consistent(self) -> RigidLengths:
        if len(self.pairs) != len(self.lengths_mm):
            raise ValueError(f"{len(self.pairs)} rigid pairs but {len(self.lengths_mm)} lengths")
        if not len(self.sphere_joints) == len(self.sphere_centres_mm) == len(self.sphere_radii_mm):
            raise ValueError("sphere_joints, sphere_centres_mm and sphere_radii_mm must have one entry per joint")
        if any(a == b or min(a, b) < 0 for a, b in self.pairs) or any(j < 0 for j in self.sphere_joints):
            raise ValueError("rigid pairs must join two different joints with non-negative indices")
        return self

    def check_joints(self, joints: int) -> None:
        """Raise when a pair or sphere names a joint the skeleton does not have."""
        used = [j for pair in self.pairs for j in pair] + list(self.sphere_joints)
        if used and max(used) >= joints:
            raise ValueError(f"rigid lengths name joint {max(used)}, but the skeleton has {joints} joints")

    @cached_property
    def pair_index(self) -> np.ndarray:
        """(K, 2) joint indices of the pairs."""
        return np.array(self.pairs, int).reshape(-1, 2)

    @cached_property
    def reference_lengths(self) -> np.ndarray:
        """(K,) the training lengths, mm."""
        return np.asarray(self.lengths_mm, np.float32)

    @cached_property
    def spheres(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(S,) joint indices, (S, 3) centres and (S,) radii (mm) of the fixed-point spheres."""
        return (np.array(self.sphere_joints, int), np.array(self.sphere_centres_mm, np.float32).reshape(-1, 3),
                np.array(self.sphere_radii_mm, np.float32))

    @cached_property
    def colours(self) -> list[np.ndarray]:
        """The pairs split into groups that share no joint, so each group is projected at once."""
        groups: list[list[int]] = []
        for k, (a, b) in enumerate(self.pairs):
            for group in groups:
                if all(a not in self.pairs[g] and b not in self.pairs[g] for g in group):
                    group.append(k)
                    break
            else:
                groups.append([k])
        return [np.array(g) for g in groups]


def _fit_sphere(points: np.ndarray) -> tuple[np.ndarray, float, float]:
    """Least-squares sphere through (F, 3) points: centre, radius, std of the distances to the centre."""
    design = np.concatenate([2 * points, np.ones((len(points), 1))], axis=1)
    solution, *_ = np.linalg.lstsq(design, (points**2).sum(axis=1), rcond=None)
    centre = solution[:3]
    distance = np.linalg.norm(points - centre, axis=1)
    return centre, float(distance.mean()), float(distance.std())


def find_rigid_lengths(windows: np.ndarray, tolerance_mm: float = 1.0) -> RigidLengths:
    """Every joint pair, and every joint and fixed point, whose distance varies by less than
    ``tolerance_mm`` (std) over ``windows`` (N, T, J, 3)."""
    frames = windows.reshape(-1, *windows.shape[-2:]).astype(np.float64)
    pairs, lengths = [], []
    for a in range(frames.shape[1]):
        distance = np.linalg.norm(frames[:, a + 1:] - frames[:, a:a + 1], axis=-1)  # (F, J - a - 1)
        for offset in np.flatnonzero(distance.std(axis=0) < tolerance_mm):
            pairs.append((a, a + 1 + int(offset)))
            lengths.append(float(distance[:, offset].mean()))
    joints, centres, radii = [], [], []
    for j in range(frames.shape[1]):
        centre, radius, spread = _fit_sphere(frames[:, j])
        if spread < tolerance_mm:
            joints.append(j)
            centres.append(tuple(float(c) for c in centre))
            radii.append(radius)
    return RigidLengths(pairs=pairs, lengths_mm=lengths, sphere_joints=joints, sphere_centres_mm=centres, sphere_radii_mm=radii)


def _nanmedian(values: np.ndarray, axis: int) -> np.ndarray:
    """np.nanmedian (NaN where a slice has no value): sorting puts the NaNs last, so the median of each slice is read
    off its count of values. numpy's own takes most of a live repair's time on windows this small."""
    ordered = np.moveaxis(np.sort(values, axis=axis), axis, -1)
    if ordered.shape[-1] == 0:
        return np.full(ordered.shape[:-1], np.nan, values.dtype)
    count = (~np.isnan(ordered)).sum(axis=-1, keepdims=True)
    low = np.take_along_axis(ordered, np.maximum(count - 1, 0) // 2, axis=-1)
    high = np.take_along_axis(ordered, count // 2 - (count == 0), axis=-1)
    return np.where(count > 0, (low + high) / 2, np.nan)[..., 0]


def measured_lengths(rigid: RigidLengths, positions: np.ndarray, exact: np.ndarray,
                     tolerance_mm: float = 5.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """What an input says about its lengths (positions (B, T, J, 3) mm, exact (B, T, J)).

    Returns the (B, K) pair lengths: medians over the frames where both ends were seen exactly
    (a subject with other proportions keeps its own; the training length where a pair was never
    seen); (B,) how much the seen lengths vary (median over pairs of their std, mm; NaN when no
    pair was seen), which tells an exact observation from a noisy one; and (B, S) whether each
    fixed-point sphere holds for the input (its exactly seen joints lie on it within ``tolerance_mm``).
    """
    a, b = rigid.pair_index.T
    distance = np.linalg.norm(np.nan_to_num(positions[..., b, :] - positions[..., a, :]), axis=-1)  # (B, T, K)
    seen = np.where(exact[..., a] & exact[..., b], distance, np.nan)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # pairs never seen: all-NaN columns
        median = _nanmedian(seen, axis=1)
        spread = _nanmedian(np.nanstd(seen, axis=1), axis=1)
    lengths = np.where(np.isnan(median), rigid.reference_lengths, median)
    return lengths, spread, spheres_hold(rigid, positions, exact, tolerance_mm)


def spheres_hold(rigid: RigidLengths, positions: np.ndarray, exact: np.ndarray, tolerance_mm: float = 5.0) -> np.ndarray:
    """(B, S) whether each fixed-point sphere holds for the input: its exactly seen joints lie on it within
    ``tolerance_mm`` (the spheres are fixed in the training data's frame, so this depends on the frame, unlike the
    lengths)."""
    joints, centres, radii = rigid.spheres
    off_sphere = np.abs(np.linalg.norm(np.nan_to_num(positions[..., joints, :]) - centres, axis=-1) - radii)  # (B, T, S)
    sphere_error = _nanmedian(np.where(exact[..., joints], off_sphere, np.nan), axis=1)  # NaN: never seen
    return ~(sphere_error > tolerance_mm)


def enforce_rigid_lengths(positions: np.ndarray, movable: np.ndarray, rigid: RigidLengths, *, lengths: np.ndarray | None = None,
                          anchors: np.ndarray | None = None, spheres: np.ndarray | None = None, iterations: int = SWEEPS) -> np.ndarray:
    """Move joints onto the rigid lengths (Gauss-Seidel over the spheres, then over groups of pairs that share no joint).

    positions (B, T, J, 3) mm; movable (B, T, J) in [0, 1]: how freely each joint moves (0: fixed);
    lengths (B, K) (default: the training lengths); anchors (B, T, J): the fixed joints a pair may
    pull towards (default: every fixed joint; pass the exactly seen ones so that noisy joints kept
    as observed do not drag their neighbours); spheres (B, S): which fixed-point spheres hold
    (default: all). A pair with no movable end is left alone.
    """
    b, t, j, _ = positions.shape
    # Joint-major (J, 3, B*T): a group's joints are whole rows, so each step is a few array operations whatever B is.
    x = np.ascontiguousarray(positions.astype(np.float32).transpose(2, 3, 0, 1).reshape(j, 3, b * t))

    def joint_major(values: np.ndarray) -> np.ndarray:  # (B, T, J) -> (J, 1, B*T)
        return np.broadcast_to(values, (b, t, j)).transpose(2, 0, 1).reshape(j, 1, b * t)

    def per_frame(values: np.ndarray) -> np.ndarray:  # (B, N) -> (N, 1, B*T)
        return np.repeat(values.T, t, axis=1)[:, None, :]

    weight = np.asarray(movable, np.float32)
    usable = joint_major(np.ones(weight.shape, bool) if anchors is None else (weight > 0) | anchors)
    weight = joint_major(weight)
    pairs = rigid.pair_index
    target = per_frame(np.broadcast_to(rigid.reference_lengths if lengths is None else lengths.astype(np.float32),
                                       (b, len(pairs))))
    groups = []
    for group in rigid.colours:
        first, second = pairs[group].T
        wa, wb = weight[first], weight[second]
        total = wa + wb
        on = (total > 0) & usable[first] & usable[second]
        share_a = np.where(on, wa / np.maximum(total, 1e-12), 0.0).astype(np.float32)
        share_b = np.where(on, wb / np.maximum(total, 1e-12), 0.0).astype(np.float32)
        # Both ends of a group's pairs in one index (no joint is in two pairs of a group): one gather, one scatter.
        groups.append((np.concatenate([first, second]), len(group), np.concatenate([share_a, -share_b]), target[group]))
    joints, centres, radii = rigid.spheres
    centres, radii = centres[:, :, None], radii[:, None, None]
    held = np.ones((b, len(joints)), bool) if spheres is None else spheres
    sphere_share = weight[joints] * per_frame(held)
    for _ in range(iterations):
        if len(joints):
            d = x[joints] - centres
            x[joints] -= sphere_share * d * (1.0 - radii / np.maximum(np.sqrt((d * d).sum(axis=1, keepdims=True)), 1e-9))
        for ends, k, shares, length in groups:
            both = x[ends]
            d = both[k:] - both[:k]
            d *= 1.0 - length / np.maximum(np.sqrt((d * d).sum(axis=1, keepdims=True)), 1e-9)
            x[ends] = both + shares * np.concatenate([d, d])
    return x.reshape(j, 3, b, t).transpose(2, 3, 0, 1).astype(positions.dtype)


def guess_on_rigid_lengths(guess: np.ndarray, values: np.ndarray, seen: np.ndarray, rigid: RigidLengths,
                           tolerance_mm: float = 5.0, leave: np.ndarray | None = None, iterations: int = SWEEPS) -> np.ndarray:
    """A first guess (B, T, J, 3) with its missing joints moved onto the lengths the input shows.

    A continuation of fast motion over a long gap at a window's end can leave a knee half a metre
    off its hip; on the lengths, the guess starts far closer. ``values`` (B, T, J, 3) and ``seen``
    (B, T, J) are the observation; windows marked in ``leave`` (B,), and those whose seen lengths
    stretch (noisy), keep the guess as it is: their observations are no anchors.
    """
    seen = np.asarray(seen, bool)
    lengths, stretch, spheres = measured_lengths(rigid, values, seen, tolerance_mm)
    keep = stretch > tolerance_mm if leave is None else np.asarray(leave, bool) | (stretch > tolerance_mm)
    projected = enforce_rigid_lengths(guess, (~seen).astype(np.float32), rigid, lengths=lengths, anchors=seen, spheres=spheres,
                                      iterations=iterations)
    return np.where(keep[:, None, None, None], guess, projected).astype(guess.dtype, copy=False)
