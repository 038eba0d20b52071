#!/usr/bin/python3
"""gpmap-gp multiclass (Reid's multi-class GP, thesis 2.7.1) against scikit-learn's
GaussianProcessClassifier (one-vs-rest Laplace, constant x RBF kernel, optimised) on three
concentric rings with 6 % label noise, the problem of thesis section 5.1.2 made harder.

Usage: multiclass_against_scikit_learn.py GPMAP_GP_BINARY

For each ring width and seed: 300 training points, 2,000 test points.

Reid's method (the default, with its leave-one-out softmax temperature and length-scale floor):
the log loss at most 1.2 x the library's on every problem; the accuracy at least the library's
minus 0.03 on every problem and minus 0.006 on average. The widest rings are where eq 2.80 has
no interior optimum for the middle ring's length scale (docs/multiclass.md), which costs up to
2.8 points there. It also checks the two causes the defaults fix: eq 2.78 without the
temperature (--calibration none) has a log loss above 1.5 x the library's, and a search with
restarts keeps the accuracy (before the floor, one class's length scale fell to e^-7 and that
class vanished: 0.64 against 0.88).

One-vs-rest (--method one-vs-rest, the library's construction with the thesis's Laplace
classifier): accuracy at least the library's minus 0.002 and log loss at most 1.1 x it on
every problem.
"""
import os
import subprocess
import sys
import tempfile

import numpy as np
from sklearn.gaussian_process import GaussianProcessClassifier
from sklearn.gaussian_process.kernels import RBF, ConstantKernel


def rings(count, seed, width, label_noise=0.06):
    random = np.random.default_rng(seed)
    truth = random.integers(0, 3, count)
    radius = 1.0 + truth + random.normal(0.0, width, count)
    angle = random.uniform(0.0, 2.0 * np.pi, count)
    points = np.c_[radius * np.cos(angle), radius * np.sin(angle)]
    labels = truth.copy()
    flipped = random.uniform(size=count) < label_noise
    labels[flipped] = random.integers(0, 3, flipped.sum())
    return points, labels


def scores(probability, labels):
    accuracy = float((probability.argmax(1) == labels).mean())
    chosen = np.maximum(probability[np.arange(len(labels)), labels], 1e-300)
    return accuracy, float(-np.log(chosen).mean())


def run_gpmap(binary, directory, train, labels, test, extra):
    train_path = os.path.join(directory, "train.csv")
    test_path = os.path.join(directory, "test.csv")
    out_path = os.path.join(directory, "out.csv")
    with open(train_path, "w") as out:
        out.writelines("point,%.17g,%.17g,%d\n" % (x, y, c) for (x, y), c in zip(train, labels))
    with open(test_path, "w") as out:
        out.writelines("point,%.17g,%.17g\n" % (x, y) for x, y in test)
    subprocess.run([binary, "multiclass", "--kernel", "se(ell=1,sf2=1)", "--train", train_path,
                    "--test", test_path, "--out", out_path, "--optimize", "lml"] + extra,
                   check=True, stdout=subprocess.DEVNULL)
    return np.loadtxt(out_path, delimiter=",")[:, 1:]


def main():
    binary = sys.argv[1]
    failures = []
    library_accuracies, gpmap_accuracies = [], []
    with tempfile.TemporaryDirectory() as directory:
        for width in (0.1, 0.2, 0.3):
            for seed in (4, 5):
                train, labels = rings(300, seed, width)
                test, test_labels = rings(2000, seed + 100, width)
                library = GaussianProcessClassifier(ConstantKernel(1.0) * RBF(1.0), random_state=0)
                library_accuracy, library_loss = scores(
                    library.fit(train, labels).predict_proba(test), test_labels)
                accuracy, loss = scores(run_gpmap(binary, directory, train, labels, test, []),
                                        test_labels)
                _, thesis_loss = scores(run_gpmap(binary, directory, train, labels, test,
                                                  ["--calibration", "none"]), test_labels)
                restarted_accuracy, _ = scores(run_gpmap(binary, directory, train, labels, test,
                                                         ["--restarts", "6"]), test_labels)
                ovr_accuracy, ovr_loss = scores(run_gpmap(binary, directory, train, labels, test,
                                                          ["--method", "one-vs-rest"]), test_labels)
                print("  one-vs-rest: accuracy %.4f log loss %.4f" % (ovr_accuracy, ovr_loss))
                library_accuracies.append(library_accuracy)
                gpmap_accuracies.append(accuracy)
                print("width %.1f seed %d: scikit-learn accuracy %.4f log loss %.4f; gpmap %.4f %.4f"
                      " (%.2f x); eq 2.78 alone log loss %.4f; with 6 restarts accuracy %.4f"
                      % (width, seed, library_accuracy, library_loss, accuracy, loss,
                         loss / library_loss, thesis_loss, restarted_accuracy), flush=True)
                name = "width %.1f seed %d" % (width, seed)
                if loss > 1.2 * library_loss:
                    failures.append("%s: log loss %.4f > 1.2 x %.4f" % (name, loss, library_loss))
                if accuracy < library_accuracy - 0.03:
                    failures.append("%s: accuracy %.4f < %.4f - 0.03" % (name, accuracy, library_accuracy))
                if restarted_accuracy < library_accuracy - 0.03:
                    failures.append("%s: with restarts accuracy %.4f < %.4f - 0.03"
                                    % (name, restarted_accuracy, library_accuracy))
                if thesis_loss < 1.5 * library_loss:
                    failures.append("%s: eq 2.78 alone now has log loss %.4f < 1.5 x %.4f: the"
                                    " temperature's reason is gone, update docs/multiclass.md"
                                    % (name, thesis_loss, library_loss))
                if ovr_accuracy < library_accuracy - 0.002:
                    failures.append("%s: one-vs-rest accuracy %.4f < %.4f - 0.002"
                                    % (name, ovr_accuracy, library_accuracy))
                if ovr_loss > 1.1 * library_loss:
                    failures.append("%s: one-vs-rest log loss %.4f > 1.1 x %.4f"
                                    % (name, ovr_loss, library_loss))
    mean_library, mean_gpmap = np.mean(library_accuracies), np.mean(gpmap_accuracies)
    print("mean accuracy: scikit-learn %.4f, gpmap %.4f" % (mean_library, mean_gpmap))
    if mean_gpmap < mean_library - 0.006:
        failures.append("mean accuracy %.4f < %.4f - 0.006" % (mean_gpmap, mean_library))
    for failure in failures:
        print("FAIL: " + failure)
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
