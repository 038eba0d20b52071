#!/usr/bin/env python3
"""BGKOctoMap (Doherty, Wang & Englot, ICRA 2017; Bayesian generalized kernel inference) scored
on compare_maps' split.

A port, in numpy, of the published method as la3dm's BGKOctoMap implements it
(github.com/RobustFieldAutonomyLab/la3dm): each cell of a regular grid (`--resolution`, la3dm's
octree leaves) holds Beta pseudo-counts (A, B), starting from the prior (`--prior`, 0.001 each).
Every scan is turned into training points: its returns, voxel-downsampled (`--downsample`, the
centroid of the returns in each voxel), with label 1; for each downsampled return, free points
along its beam from the sensor every `--free-resolution` metres and one `--free-resolution`
short of the return, plus the sensor's position, all voxel-downsampled the same way, with label
0. Every training point x with label y adds k(|c - x|) y to A and k(|c - x|) (1 - y) to B of
every cell centre c, with the sparse kernel of Melkumyan & Ramos (2009),

  k(d) = sf2 ((2 + cos(2 pi r)) (1 - r) / 3 + sin(2 pi r) / (2 pi)),  r = d / ell,  0 for r >= 1.

la3dm updates only the cells of blocks near the scan's points with the points of the
neighbouring blocks; with ell no larger than a block (0.4 m at depth 3) that is every cell
within ell of a point, so the sums here are the same. A test point gets its cell's
p = A / (A + B) (0.5 where no point ever reached). la3dm runs in 3D: cell centres lie half a
cell above the z = 0 plane of 2D points, which `--z-offset` (resolution / 2) keeps.

Input: the files `compare_maps --export-dir DIR` writes (a scan is a run of training beams with
the same sensor position). Output: one Markdown row per setting (AUC, NLL with p clipped to
[1e-3, 1 - 1e-3], ECE over 10 bins), after the methods of the test file scored the same way.

  python3 tests/bench/bgk_octomap.py DIR/intel_seed1 [DIR/csail_seed1 ...]
      [--ell 0.2] [--free-resolution 0.5] [--resolution 0.1]    # la3dm's bgkoctomap.yaml
  python3 tests/bench/bgk_octomap.py DIR/csail_seed1 --ell 0.1 0.2 0.3 --free-resolution 0.1 0.5
  python3 tests/bench/bgk_octomap.py DIR/intel_seed1 --pool 0.6    # gpmap and BGK pooled

Needs numpy and scikit-learn (Debian: python3-sklearn). Checked by bgk_octomap_test.py.
"""
import argparse
import math
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from bayesian_hilbert_map import (  # noqa: E402
    TABLE_HEADER, ece, load_split_and_print_its_methods, nll, roc_auc)


def sparse_kernel(d, ell, sf2=1.0):
    """Melkumyan and Ramos's sparse covariance (la3dm's covSparse), 0 from d = ell on."""
    r = np.asarray(d, dtype=float) / ell
    k = sf2 * ((2.0 + np.cos(2.0 * math.pi * r)) * (1.0 - r) / 3.0
               + np.sin(2.0 * math.pi * r) / (2.0 * math.pi))
    return np.where(r < 1.0, np.maximum(k, 0.0), 0.0)


def scans_of(beams):
    """Scan index of each beam: consecutive beams with the same sensor position."""
    change = np.any(beams[1:, :2] != beams[:-1, :2], axis=1)
    return np.concatenate(([0], np.cumsum(change)))


def downsample(scan, xy, leaf):
    """PCL's VoxelGrid per scan: the centroid of each scan's points in each voxel of `leaf`
    (voxels at multiples of `leaf`). Returns (scan, xy) of the centroids."""
    if leaf <= 0 or len(xy) == 0:
        return scan, xy
    voxel = np.floor(xy / leaf).astype(np.int64)
    keys = np.stack((scan, voxel[:, 0], voxel[:, 1]), 1)
    unique, inverse = np.unique(keys, axis=0, return_inverse=True)
    inverse = inverse.ravel()
    count = np.bincount(inverse)
    centroid = np.stack([np.bincount(inverse, weights=xy[:, i]) / count for i in range(2)], 1)
    return unique[:, 0], centroid


def training_points(beams, downsample_leaf, free_resolution):
    """la3dm's get_training_data for every scan: (xy, label) arrays."""
    scan = scans_of(beams)
    hit_scan, hits = downsample(scan, beams[:, 2:4], downsample_leaf)
    # The sensor position of each scan.
    first = np.concatenate(([0], np.flatnonzero(np.diff(scan)) + 1))
    origin = beams[first, :2][hit_scan]
    delta = hits - origin
    length = np.hypot(delta[:, 0], delta[:, 1])
    # d = f, 2f, ... while d < l; then l - f if l > f.
    steps = np.where(length > 0, np.ceil(length / free_resolution) - 1, 0).astype(int)
    steps = np.maximum(steps, 0)
    beam = np.repeat(np.arange(len(hits)), steps)
    start = np.repeat(np.cumsum(steps) - steps, steps)
    k = np.arange(len(beam)) - start + 1
    along = k * free_resolution
    last = np.flatnonzero(length > free_resolution)
    beam = np.concatenate((beam, last, np.arange(len(hits))))
    along = np.concatenate((along, length[last] - free_resolution, np.zeros(len(hits))))
    unit = delta / np.maximum(length, 1e-12)[:, None]
    free = origin[beam] + along[:, None] * unit[beam]
    free_scan, free = downsample(hit_scan[beam], free, downsample_leaf)
    xy = np.concatenate((hits, free))
    label = np.concatenate((np.ones(len(hits)), np.zeros(len(free))))
    return xy, label


class CountGrid:
    """Beta pseudo-counts on the cells of a regular grid (centres at (i + 1/2) resolution)."""

    def __init__(self, lower, upper, resolution, prior):
        self.resolution = resolution
        self.origin = np.floor(lower / resolution).astype(np.int64)
        self.shape = np.floor(upper / resolution).astype(np.int64) - self.origin + 1
        self.a = np.full(int(self.shape.prod()), prior)
        self.b = np.full(int(self.shape.prod()), prior)

    def cell(self, xy):
        """Flat cell index and whether the point is on the grid."""
        index = np.floor(xy / self.resolution).astype(np.int64) - self.origin
        inside = np.all((index >= 0) & (index < self.shape), axis=1)
        index = np.clip(index, 0, self.shape - 1)
        return index[:, 0] * self.shape[1] + index[:, 1], inside

    def add(self, xy, label, ell, sf2=1.0, z_offset=0.0, chunk=200_000):
        reach = int(math.ceil(ell / self.resolution))
        offsets = np.arange(-reach, reach + 1)
        ox, oy = [o.ravel() for o in np.meshgrid(offsets, offsets, indexing="ij")]
        size = len(self.a)
        for first in range(0, len(xy), chunk):
            points, y = xy[first:first + chunk], label[first:first + chunk]
            base = np.floor(points / self.resolution).astype(np.int64) - self.origin
            ix = base[:, 0:1] + ox[None, :]
            iy = base[:, 1:2] + oy[None, :]
            cx = (ix + self.origin[0] + 0.5) * self.resolution
            cy = (iy + self.origin[1] + 0.5) * self.resolution
            d = np.sqrt((cx - points[:, 0:1]) ** 2 + (cy - points[:, 1:2]) ** 2 + z_offset**2)
            k = sparse_kernel(d, ell, sf2)
            inside = (ix >= 0) & (iy >= 0) & (ix < self.shape[0]) & (iy < self.shape[1])
            k[~inside] = 0.0
            flat = np.where(inside, ix * self.shape[1] + iy, 0).ravel()
            self.a += np.bincount(flat, weights=(k * y[:, None]).ravel(), minlength=size)
            self.b += np.bincount(flat, weights=(k * (1.0 - y[:, None])).ravel(), minlength=size)

    def probability(self, xy):
        cell, inside = self.cell(xy)
        p = self.a[cell] / (self.a[cell] + self.b[cell])
        return np.where(inside, p, 0.5)


def fit_and_predict(beams, test_xy, ell, free_resolution, resolution=0.1, downsample_leaf=0.1,
                    prior=0.001, sf2=1.0, z_offset=None):
    xy, label = training_points(beams, downsample_leaf, free_resolution)
    margin = ell + resolution
    lower, upper = xy.min(0) - margin, xy.max(0) + margin
    grid = CountGrid(lower, upper, resolution, prior)
    grid.add(xy, label, ell, sf2, resolution / 2.0 if z_offset is None else z_offset)
    return grid.probability(test_xy), len(label)


def opinion_pool(p_first, p_second, weight, clip=1e-4):
    """The logarithmic opinion pool: the weighted geometric mean of the two odds."""
    def logit(p):
        p = np.clip(p, clip, 1.0 - clip)
        return np.log(p / (1.0 - p))

    return 1.0 / (1.0 + np.exp(-(weight * logit(p_first) + (1.0 - weight) * logit(p_second))))


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("stems", nargs="+", help="DIR/<dataset>_seed<N> (without _train.txt)")
    parser.add_argument("--ell", type=float, nargs="+", default=[0.2])
    parser.add_argument("--free-resolution", type=float, nargs="+", default=[0.5])
    parser.add_argument("--resolution", type=float, default=0.1)
    parser.add_argument("--downsample", type=float, default=0.1)
    parser.add_argument("--prior", type=float, default=0.001)
    parser.add_argument("--pool", type=float, nargs="*", default=[],
                        help="also score the logarithmic opinion pool of gpmap (the test file's "
                             "last column) and the first setting's BGK with these weights of "
                             "gpmap: sigmoid(w logit p_gpmap + (1 - w) logit p_bgk)")
    parser.add_argument("--write-predictions", action="store_true",
                        help="write the first setting's p at the test points to <stem>_bgk.txt")
    args = parser.parse_args()
    print(TABLE_HEADER)
    for stem in args.stems:
        beams, test, labels, name = load_split_and_print_its_methods(stem)
        first = True
        for ell in args.ell:
            for free_resolution in args.free_resolution:
                start = time.time()
                p, points = fit_and_predict(beams, test[:, :2], ell, free_resolution,
                                            args.resolution, args.downsample, args.prior)
                seconds = time.time() - start
                print(f"| {name} | BGK ell {ell} m, free every {free_resolution} m | {len(labels)} | "
                      f"{roc_auc(p, labels):.3f} | {nll(p, labels):.3f} | {ece(p, labels):.3f} | "
                      f"{seconds:.0f} | {points} training points, {args.resolution} m cells |",
                      flush=True)
                if args.write_predictions and first:
                    np.savetxt(stem + "_bgk.txt", p, fmt="%.9g")
                if first:
                    for weight in args.pool:
                        pooled = opinion_pool(test[:, -1], p, weight)
                        print(f"| {name} | pool: {weight} gpmap + {1 - weight:.2g} BGK | "
                              f"{len(labels)} | {roc_auc(pooled, labels):.3f} | "
                              f"{nll(pooled, labels):.3f} | {ece(pooled, labels):.3f} | | "
                              f"weights fixed, nothing fitted to the test points |", flush=True)
                first = False
    return 0


if __name__ == "__main__":
    sys.exit(main())
