#!/usr/bin/env python3
"""Bayesian Hilbert maps (Senanayake & Ramos, CoRL 2017) scored on compare_maps' split.

A port, in numpy and scipy, of the authors' original public model (BHM/original/sbhm.py of
github.com/RansML/Bayesian_Hilbert_Maps): logistic regression on radial-basis features
exp(-gamma |x - h|^2) hinged on a regular grid of spacing `--hinge` plus an intercept, with the
Jaakkola-Jordan bound and a full Gaussian posterior over the weights (prior N(0, 1e4 I),
epsilon = 1 at the start; as in the original, each iteration's posterior is the next one's
prior); prediction by the probit approximation sigmoid(mu_a / sqrt(1 + pi s2_a / 8)). It is
fitted in one batch over all training beams, as in the authors' demos: not an online map.
Hinges that no training point reaches keep their prior exactly (their block of the posterior
decouples), so they are left out of the solve and their prior variance is added back at the
query points; features below 1e-6 are dropped. AUC and NLL are scikit-learn's.

Input: the files `compare_maps --export-dir DIR` writes. Training data, from every training
beam x0 y0 x1 y1: the return (label 1) and free points every `--free-spacing` metres from the
sensor up to `--free-end-margin` short of the return (label 0). Output: one Markdown row per
file: AUC, NLL (p clipped to [1e-3, 1 - 1e-3]) and ECE (10 bins), after the rows of the
methods in the test file scored the same way (they reproduce compare_maps' own figures).

  python3 tests/bench/bayesian_hilbert_map.py DIR/intel_seed1 [DIR/csail_seed1 ...]
      [--hinge 0.35] [--gamma 6.71] [--iterations 1]
  python3 tests/bench/bayesian_hilbert_map.py --by-distance DIR/csail_seed1   # gpmap's ranking
                                                    # by distance to the training evidence

Needs numpy and scipy (Debian: python3-sklearn brings both). The posterior is dense (about
8,000 hinges in reach on Intel, 14,000 on MIT CSAIL at 0.35 m): with Debian's reference BLAS a
fit takes hours; install libopenblas0-pthread first (minutes). Checked by
bayesian_hilbert_map_test.py.
"""
import argparse
import math
import sys
import time

import numpy as np


def roc_auc(scores, labels):
    """scikit-learn's AUC (ties count half, as evaluation.cc's RocAuc); 0.5 for one class."""
    from sklearn.metrics import roc_auc_score

    return roc_auc_score(labels, scores) if 0 < labels.sum() < len(labels) else 0.5


def nll(probabilities, labels, clip=1e-3):
    """Mean negative log likelihood with p clipped as evaluation.cc's."""
    from sklearn.metrics import log_loss

    return log_loss(labels, np.clip(probabilities, clip, 1.0 - clip), labels=[0, 1])


def ece(probabilities, labels, bins=10):
    index = np.minimum(bins - 1, (np.clip(probabilities, 0, 1) * bins).astype(int))
    total = 0.0
    for b in range(bins):
        mask = index == b
        if mask.any():
            total += mask.sum() / len(labels) * abs(labels[mask].mean() - probabilities[mask].mean())
    return total


def training_points(beams, free_spacing, free_end_margin):
    """Returns (xy, label) arrays: each beam's return and its free points."""
    x0, y0, x1, y1 = beams.T
    d = np.hypot(x1 - x0, y1 - y0)
    counts = np.maximum(0, np.floor((d - free_end_margin) / free_spacing + 1e-12)).astype(int)
    beam = np.repeat(np.arange(len(d)), counts)
    # Position k (1-based) within each beam's run of free points.
    first = np.repeat(np.cumsum(counts) - counts, counts)
    k = np.arange(len(beam)) - first + 1
    t = (k * free_spacing) / np.maximum(d[beam], 1e-12)
    free = np.stack((x0[beam] + t * (x1[beam] - x0[beam]), y0[beam] + t * (y1[beam] - y0[beam])), 1)
    hits = np.stack((x1, y1), 1)
    xy = np.concatenate((hits, free))
    label = np.concatenate((np.ones(len(hits)), np.zeros(len(free))))
    return xy, label


class HingeGrid:
    """A regular grid of hinge points and the sparse RBF features of points on it."""

    def __init__(self, lower, upper, spacing, gamma, cutoff=1e-6):
        self.lower = lower
        self.spacing = spacing
        self.gamma = gamma
        self.shape = np.maximum(1, np.ceil((upper - lower) / spacing).astype(int) + 1)
        radius = math.sqrt(-math.log(cutoff) / gamma)
        self.reach = int(math.ceil(radius / spacing))
        self.cutoff = cutoff

    @property
    def size(self):
        return int(self.shape[0] * self.shape[1])

    def features(self, xy):
        """(index, weight) arrays of shape (n, (2 reach + 1)^2); weight 0 where dropped."""
        cell = np.floor((xy - self.lower) / self.spacing + 0.5).astype(int)
        offsets = np.arange(-self.reach, self.reach + 1)
        ox, oy = np.meshgrid(offsets, offsets, indexing="ij")
        ix = cell[:, 0:1] + ox.ravel()[None, :]
        iy = cell[:, 1:2] + oy.ravel()[None, :]
        inside = (ix >= 0) & (iy >= 0) & (ix < self.shape[0]) & (iy < self.shape[1])
        hx = self.lower[0] + ix * self.spacing
        hy = self.lower[1] + iy * self.spacing
        weight = np.exp(-self.gamma * ((xy[:, 0:1] - hx) ** 2 + (xy[:, 1:2] - hy) ** 2))
        weight[~inside | (weight < self.cutoff)] = 0.0
        index = np.where(inside, ix * self.shape[1] + iy, 0)
        return index, weight

    def cell(self, xy):
        """The hinge each point is nearest to, as one integer (points of one cell share their
        feature indices)."""
        cell = np.floor((xy - self.lower) / self.spacing + 0.5).astype(np.int64)
        # Beyond `reach` outside the grid a point has no hinge at all: one group for those.
        r = self.reach + 1
        cell = np.clip(cell, -r, self.shape + r - 1) + r
        return cell[:, 0] * (self.shape[1] + 2 * r) + cell[:, 1]


def columns_of(index, weight, columns):
    """Features (grid.features) over the hinges `columns` maps to (-1: not a column) as padded
    (column, weight) arrays, the intercept (weight 1, the original's bias feature) last; plus
    the squared weight each point has on hinges outside the columns."""
    column = columns[index]
    outside = np.where(column < 0, weight**2, 0.0).sum(1)
    weight = np.where(column < 0, 0.0, weight)
    column = np.where(column < 0, 0, column)
    intercept = int(columns.max()) + 1
    column = np.hstack((column, np.full((len(index), 1), intercept)))
    weight = np.hstack((weight, np.ones((len(index), 1))))
    return column, weight, outside


def latent(mu, covariance, column, weight, cell):
    """Mean and variance of w . phi(x) for padded features; the points of one cell share their
    columns, so each cell's block of the covariance is gathered once."""
    mean = (weight * mu[column]).sum(1)
    variance = np.empty(len(column))
    order = np.argsort(cell, kind="stable")
    boundaries = np.flatnonzero(np.diff(cell[order])) + 1
    for group in np.split(order, boundaries):
        c = column[group[0]]
        w = weight[group]
        variance[group] = ((w @ covariance[np.ix_(c, c)]) * w).sum(1)
    return mean, variance


def fit(grid, xy, label, iterations, prior_precision=1e-4):
    """The original model (BHM/original/sbhm.py): full Gaussian posterior over the weights of
    the hinges within reach of some training point and an intercept, prior N(0, 1e4 I), the
    Jaakkola-Jordan bound from epsilon = 1, each iteration's posterior the next one's prior.
    Hinges no training point reaches keep their prior exactly (their block decouples), so they
    are left out of the solve and added back in predict()."""
    import scipy.linalg
    from scipy import sparse

    index, weight = grid.features(xy)
    used = np.zeros(grid.size, bool)
    used[index[weight > 0]] = True
    columns = np.full(grid.size, -1)
    columns[used] = np.arange(used.sum())
    dimension = int(used.sum()) + 1
    column, weight, _ = columns_of(index, weight, columns)
    rows = np.repeat(np.arange(len(label)), column.shape[1])
    features = sparse.csr_matrix((weight.ravel(), (rows, column.ravel())),
                                 shape=(len(label), dimension))
    mu = np.zeros(dimension)
    precision = prior_precision * np.eye(dimension)
    epsilon = np.ones(len(label))
    cell = grid.cell(xy)
    for iteration in range(iterations):
        lam = 0.5 / epsilon * (1.0 / (1.0 + np.exp(-epsilon)) - 0.5)
        right = precision @ mu + features.T @ (label - 0.5)
        precision = precision + 2.0 * (features.T @ features.multiply(lam[:, None]).tocsr()).toarray()
        factor = scipy.linalg.cho_factor(precision, lower=True)
        mu = scipy.linalg.cho_solve(factor, right)
        covariance = scipy.linalg.cho_solve(factor, np.eye(dimension))
        if iteration + 1 < iterations:
            mean, variance = latent(mu, covariance, column, weight, cell)
            epsilon = np.sqrt(variance + mean**2)
    return columns, mu, covariance


def predict(grid, model, xy, prior_variance=1e4):
    columns, mu, covariance = model
    column, weight, outside = columns_of(*grid.features(xy), columns)
    mean, variance = latent(mu, covariance, column, weight, grid.cell(xy))
    variance += prior_variance * outside
    return 1.0 / (1.0 + np.exp(-mean / np.sqrt(1.0 + math.pi * variance / 8.0)))


def by_distance(beams, test, column, name):
    """Prints AUC and NLL of one method's column by the test points' distance to the nearest
    training evidence (returns and free points every 0.1 m)."""
    from scipy.spatial import cKDTree

    evidence, _ = training_points(beams, 0.1, 0.1)
    distance, _ = cKDTree(evidence).query(test[:, :2])
    labels = test[:, 2].astype(int)
    p = test[:, column]
    p_clipped = np.clip(p, 1e-3, 1 - 1e-3)
    loss = -np.where(labels == 1, np.log(p_clipped), np.log(1 - p_clipped))
    print(f"| {name} | distance m | points | AUC | NLL | share of the NLL |")
    print("|---|---|---|---|---|---|")
    for low, high in [(0, 0.05), (0.05, 0.1), (0.1, 0.2), (0.2, 0.5), (0.5, 1), (1, math.inf)]:
        inside = (distance >= low) & (distance < high)
        if not inside.any():
            continue
        print(f"| | {low}-{high} | {inside.mean():.1%} | {roc_auc(p[inside], labels[inside]):.3f} | "
              f"{loss[inside].mean():.3f} | {loss[inside].sum() / loss.sum():.0%} |")


TABLE_HEADER = ("| dataset | method | test points | AUC | NLL | ECE | fit s | notes |\n"
                "|---|---|---|---|---|---|---|---|")


def load_split_and_print_its_methods(stem):
    """Reads one exported split; prints a row for each method of its test file (they reproduce
    compare_maps' own figures). Returns (beams, test, labels, name)."""
    beams = np.loadtxt(stem + "_train.txt", ndmin=2)
    with open(stem + "_test.txt") as header_file:
        columns = header_file.readline().split()
    test = np.loadtxt(stem + "_test.txt", skiprows=1, ndmin=2)
    labels = test[:, 2].astype(int)
    name = stem.rsplit("/", 1)[-1]
    for c, method in enumerate(columns[3:], start=3):
        p = test[:, c]
        print(f"| {name} | {method.replace('_', ' ')} | {len(labels)} | {roc_auc(p, labels):.3f} | "
              f"{nll(p, labels):.3f} | {ece(p, labels):.3f} | | |")
    return beams, test, labels, name


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("stems", nargs="+", help="DIR/<dataset>_seed<N> (without _train.txt)")
    parser.add_argument("--hinge", type=float, default=0.35, help="hinge spacing, metres")
    parser.add_argument("--gamma", type=float, default=6.71, help="RBF gamma, 1/m^2")
    parser.add_argument("--iterations", type=int, default=1)
    parser.add_argument("--free-spacing", type=float, default=0.5)
    parser.add_argument("--free-end-margin", type=float, default=0.1)
    parser.add_argument("--write-predictions", action="store_true",
                        help="append a BHM column to each test file's predictions as "
                             "<stem>_bhm.txt")
    parser.add_argument("--by-distance", action="store_true",
                        help="instead of fitting BHM, print the last method of each test file "
                             "(gpmap) by the distance to the nearest training evidence")
    args = parser.parse_args()
    if args.by_distance:
        for stem in args.stems:
            test = np.loadtxt(stem + "_test.txt", skiprows=1, ndmin=2)
            by_distance(np.loadtxt(stem + "_train.txt", ndmin=2), test, test.shape[1] - 1,
                        stem.rsplit("/", 1)[-1])
        return 0
    print(TABLE_HEADER)
    for stem in args.stems:
        beams, test, labels, name = load_split_and_print_its_methods(stem)
        xy, label = training_points(beams, args.free_spacing, args.free_end_margin)
        start = time.time()
        margin = 2.0 * args.hinge
        grid = HingeGrid(xy.min(0) - margin, xy.max(0) + margin, args.hinge, args.gamma)
        model = fit(grid, xy, label, args.iterations)
        p = predict(grid, model, test[:, :2])
        seconds = time.time() - start
        print(f"| {name} | BHM {args.hinge} m, gamma {args.gamma} | {len(labels)} | "
              f"{roc_auc(p, labels):.3f} | {nll(p, labels):.3f} | {ece(p, labels):.3f} | "
              f"{seconds:.0f} | {len(model[1]) - 1} of {grid.size} hinges in reach, {len(label)} training points, "
              f"{args.iterations} iteration(s) |", flush=True)
        if args.write_predictions:
            np.savetxt(stem + "_bhm.txt", p, fmt="%.9g")
    return 0


if __name__ == "__main__":
    sys.exit(main())
