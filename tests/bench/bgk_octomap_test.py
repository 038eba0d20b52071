#!/usr/bin/env python3
"""Checks tests/bench/bgk_octomap.py against straightforward computations:

- the sparse kernel against its closed form at r = 0, 1/2, 1 and beyond, and its continuity;
- its training points against la3dm's get_training_data written as loops over scans and beams
  (a dictionary of voxels for the downsampling, beam_sample's while loop);
- the counts and p at test points against a brute-force sum over every training point for
  each test point's cell centre;
- the opinion pool against the weighted geometric mean of the odds.

Exits non-zero on the first mismatch.
"""
import math
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import bgk_octomap as bgk  # noqa: E402


def check(condition, message):
    if not condition:
        print("FAILED:", message)
        sys.exit(1)


def voxel_centroids(points, leaf):
    voxels = {}
    for x, y in points:
        voxels.setdefault((math.floor(x / leaf), math.floor(y / leaf)), []).append((x, y))
    return sorted(tuple(np.mean(members, axis=0)) for members in voxels.values())


def reference_training_points(beams, leaf, free_resolution):
    hits_all, frees_all = [], []
    scans = []
    for beam in beams:
        if scans and tuple(scans[-1][0][:2]) == tuple(beam[:2]):
            scans[-1].append(beam)
        else:
            scans.append([beam])
    for scan in scans:
        origin = scan[0][:2]
        hits = voxel_centroids([b[2:4] for b in scan], leaf)
        frees = []
        for hit in hits:
            hit = np.array(hit)
            length = float(np.hypot(*(hit - origin)))
            unit = (hit - origin) / length
            frees.append(tuple(origin))
            d = free_resolution
            while d < length:
                frees.append(tuple(origin + unit * d))
                d += free_resolution
            if length > free_resolution:
                frees.append(tuple(origin + unit * (length - free_resolution)))
        hits_all += hits
        frees_all += voxel_centroids(frees, leaf)
    return sorted(hits_all), sorted(frees_all)


def main():
    ell = 0.2
    check(abs(bgk.sparse_kernel(0.0, ell) - 1.0) < 1e-15, "k(0) = sf2")
    check(abs(bgk.sparse_kernel(ell / 2, ell, 2.0) - 2.0 / 6.0) < 1e-15, "k(ell/2) = sf2/6")
    check(bgk.sparse_kernel(ell, ell) == 0.0 and bgk.sparse_kernel(1.5 * ell, ell) == 0.0,
          "k = 0 from ell on")
    near = bgk.sparse_kernel(ell * (1 - 1e-6), ell)
    check(0.0 <= near < 1e-12, f"k continuous at ell ({near})")

    rng = np.random.default_rng(7)
    beams = []
    for scan in range(6):
        origin = rng.uniform(-2, 2, 2)
        if scan == 3:
            origin = beams[-1][:2]  # at the last scan's position: one scan to both, as in the port
        for angle in np.linspace(0, 2 * math.pi, 40, endpoint=False):
            d = rng.uniform(0.3, 3.0)
            beams.append(np.concatenate((origin, origin + d * np.array([math.cos(angle),
                                                                         math.sin(angle)]))))
    beams = np.array(beams)
    xy, label = bgk.training_points(beams, 0.1, 0.5)
    hits, frees = reference_training_points(beams, 0.1, 0.5)
    got_hits = sorted(map(tuple, xy[label == 1]))
    got_frees = sorted(map(tuple, xy[label == 0]))
    check(len(got_hits) == len(hits) and np.allclose(got_hits, hits, atol=1e-12),
          f"downsampled returns ({len(got_hits)} against {len(hits)})")
    check(len(got_frees) == len(frees) and np.allclose(got_frees, frees, atol=1e-12),
          f"downsampled free points ({len(got_frees)} against {len(frees)})")

    test = rng.uniform(-4, 4, (300, 2))
    test[:5] = [100.0, 100.0]  # far from everything: the prior, 0.5
    p, _ = bgk.fit_and_predict(beams, test, ell, 0.5)
    resolution, z_offset, prior = 0.1, 0.05, 0.001
    for point, got in zip(test, p):
        centre = (np.floor(point / resolution) + 0.5) * resolution
        d = np.sqrt(((xy - centre) ** 2).sum(1) + z_offset**2)
        k = np.array([bgk.sparse_kernel(v, ell) for v in d])
        a = prior + (k * label).sum()
        b = prior + (k * (1 - label)).sum()
        check(abs(got - a / (a + b)) < 1e-12, f"p at {point}: {got} against {a / (a + b)}")
    check(np.all(p[:5] == 0.5), "p far from the data is the prior's 0.5")
    check(0.05 < p.mean() < 0.95 and p.std() > 0.05, "the test points see both labels")
    # The opinion pool: the weighted geometric mean of the odds.
    a, b = np.array([0.2, 0.9]), np.array([0.6, 0.3])
    pooled = bgk.opinion_pool(a, b, 0.6)
    odds = (a / (1 - a)) ** 0.6 * (b / (1 - b)) ** 0.4
    check(np.allclose(pooled, odds / (1 + odds), atol=1e-12), "pool = weighted geometric odds")
    check(np.allclose(bgk.opinion_pool(a, a, 0.3), a, atol=1e-12), "pool of one opinion")
    print("bgk_octomap: all checks passed")
    return 0


if __name__ == "__main__":
    sys.exit(main())
