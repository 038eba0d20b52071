#!/usr/bin/env python3
"""Checks tests/bench/bayesian_hilbert_map.py against straightforward computations:

- its AUC against scikit-learn's roc_auc_score (ties included) and its NLL against log_loss;
- its training points against a loop over the beams;
- its fit and prediction (sparse features, hinges out of reach left out, each cell's
  covariance block gathered once) against the original's equations written densely over every
  hinge of the grid, with the intercept, on a small random problem.

Exits non-zero on the first mismatch.
"""
import math
import os
import sys

import numpy as np
from sklearn.metrics import log_loss, roc_auc_score

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import bayesian_hilbert_map as bhm  # noqa: E402


def check(condition, message):
    if not condition:
        print("FAILED:", message)
        sys.exit(1)


def dense_reference(grid, xy, label, iterations, queries):
    """BHM/original/sbhm.py's fit and predict_proba, dense, every hinge kept."""
    hx, hy = np.meshgrid(grid.lower[0] + grid.spacing * np.arange(grid.shape[0]),
                         grid.lower[1] + grid.spacing * np.arange(grid.shape[1]), indexing="ij")
    hinges = np.stack((hx.ravel(), hy.ravel()), 1)

    def features(points):
        d2 = ((points[:, None, :] - hinges[None, :, :]) ** 2).sum(2)
        phi = np.exp(-grid.gamma * d2)
        phi[phi < grid.cutoff] = 0.0
        return np.hstack((phi, np.ones((len(points), 1))))

    x = features(xy)
    dimension = x.shape[1]
    mu = np.zeros(dimension)
    precision = 1e-4 * np.eye(dimension)
    epsilon = np.ones(len(label))
    for _ in range(iterations):
        lam = 0.5 / epsilon * (1 / (1 + np.exp(-epsilon)) - 0.5)
        right = precision @ mu + x.T @ (label - 0.5)
        precision = precision + 2 * (x.T * lam) @ x
        covariance = np.linalg.inv(precision)
        mu = covariance @ right
        epsilon = np.sqrt(((x @ covariance) * x).sum(1) + (x @ mu) ** 2)
    q = features(queries)
    mean = q @ mu
    variance = ((q @ covariance) * q).sum(1)
    return 1 / (1 + np.exp(-mean / np.sqrt(1 + math.pi * variance / 8)))


def main():
    random = np.random.default_rng(7)

    scores = np.round(random.random(500), 2)  # ties
    labels = (random.random(500) < scores).astype(int)
    check(abs(bhm.roc_auc(scores, labels) - roc_auc_score(labels, scores)) < 1e-12, "AUC")
    clipped = np.clip(scores, 1e-3, 1 - 1e-3)
    check(abs(bhm.nll(scores, labels) - log_loss(labels, clipped)) < 1e-12, "NLL")

    beams = np.array([[0.0, 0.0, 2.3, 0.0], [1.0, 1.0, 1.0, 0.55], [0.0, 0.0, 0.0, -1.2]])
    xy, label = bhm.training_points(beams, 0.5, 0.1)
    expected = []
    for x0, y0, x1, y1 in beams:
        d = math.hypot(x1 - x0, y1 - y0)
        k = 1
        while k * 0.5 <= d - 0.1 + 1e-12:
            t = k * 0.5 / d
            expected.append((x0 + t * (x1 - x0), y0 + t * (y1 - y0), 0))
            k += 1
    got = sorted(zip(xy[:, 0].round(9), xy[:, 1].round(9), label))
    want = sorted([(round(x, 9), round(y, 9), 0) for x, y, _ in expected] +
                  [(round(b[2], 9), round(b[3], 9), 1) for b in beams])
    check(got == want, f"training points {got} != {want}")

    # A small map: occupied on a circle, free inside, hinges over a larger square so that some
    # are out of every training point's reach.
    angles = random.random(120) * 2 * math.pi
    hits = np.stack((2 * np.cos(angles), 2 * np.sin(angles)), 1)
    free = hits * random.random((120, 1)) * 0.9
    xy = np.vstack((hits, free))
    label = np.concatenate((np.ones(120), np.zeros(120)))
    grid = bhm.HingeGrid(np.array([-4.0, -4.0]), np.array([4.0, 4.0]), 0.7, 2.0)
    queries = random.uniform(-6, 6, (300, 2))  # some beyond the grid
    for iterations in (1, 3):
        model = bhm.fit(grid, xy, label, iterations)
        check(len(model[1]) - 1 < grid.size, "some hinges are out of reach")
        p = bhm.predict(grid, model, queries)
        reference = dense_reference(grid, xy, label, iterations, queries)
        error = np.abs(p - reference).max()
        check(error < 1e-6, f"{iterations} iteration(s): p differs from the dense model by {error}")
        check(roc_auc_score(label, bhm.predict(grid, model, xy)) > 0.95, "fits its own data")
    print("bayesian_hilbert_map: all checks passed")
    return 0


if __name__ == "__main__":
    sys.exit(main())
