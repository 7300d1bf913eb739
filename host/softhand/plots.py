# SPDX-License-Identifier: MIT
"""PNG figures of an internal-force calibration, in the manner of the thesis's figs. 5.7-5.9.

- ``bic.png``: BIC by degree per finger (fig. 5.7), the pick in red, the lowest-BIC degree circled,
  degrees refused by the plausibility check crossed out; below it the empirical error by degree (fig. 5.8 right);
- ``fits.png``: the sweep data with candidate fits over the board's whole domain (fig. 5.8 left / 5.9 left);
- ``residuals.png``: residual against angle with the recommended contact threshold (fig. 5.8 right / 5.9 right).

matplotlib's Agg backend only (no display needed); figures are closed after saving.
"""

import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402  (backend first)
import numpy as np  # noqa: E402


def _fingers_sorted(fits):
    return sorted(fits, key=int)


def plot_bic(fits, path):
    """BIC (eq. 3.12) and empirical error (eq. 3.6, mean squared residual) against degree, one column per
    finger (thesis figs. 5.7 and 5.8 right). ``fits``: {finger: FingerFit}."""
    keys = _fingers_sorted(fits)
    fig, axes = plt.subplots(2, len(keys), figsize=(4.2 * len(keys), 6.2), squeeze=False, sharex=True)
    for col, k in enumerate(keys):
        f = fits[k]
        ax, ax2 = axes[0][col], axes[1][col]
        deg = [c.degree for c in f.candidates]
        bic = [c.bic for c in f.candidates]
        ax.plot(deg, bic, "o-", color="tab:blue", label="BIC")
        bad = [(c.degree, c.bic) for c in f.candidates if not c.plausible]
        if bad:
            ax.plot(*zip(*bad), "x", color="grey", ms=10, mew=2, label="implausible")
        b = f.candidates[f.bic_degree - deg[0]]
        ax.plot([b.degree], [b.bic], "o", mfc="none", mec="purple", ms=13, mew=1.5, label="lowest BIC")
        ax.plot([f.degree], [f.picked.bic], "o", color="red", ms=8, label="chosen (degree %d)" % f.degree)
        ax.set_title("finger %s" % k)
        ax.set_ylabel("BIC = n ln(RSS/n) + k ln(n)")
        ax.legend(fontsize=7)
        mse = [c.rss / f.n for c in f.candidates]
        ax2.plot(deg, mse, "o-", color="tab:green")
        ax2.plot([f.degree], [mse[f.degree - deg[0]]], "o", color="red", ms=8)
        ax2.set_xlabel("polynomial degree")
        ax2.set_ylabel("empirical error (N^2, eq. 3.6)")
        ax2.set_xticks(deg)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def plot_fits(fits, data, path, max_curves=6):
    """Data (angle deg, F_m N) with candidate fits over the whole domain. ``data``: {finger: (a, f)}."""
    keys = _fingers_sorted(fits)
    fig, axes = plt.subplots(1, len(keys), figsize=(4.6 * len(keys), 3.6), squeeze=False)
    for ax, k in zip(axes[0], keys):
        f = fits[k]
        a, y = data[k]
        step = max(1, a.size // 4000)  # keep the PNG light for long recordings
        ax.plot(a[::step], y[::step], ".", ms=2, color="0.6", label="sweep data")
        lo = (f.center_cdeg - f.half_cdeg) / 100.0
        hi = (f.center_cdeg + f.half_cdeg) / 100.0
        g = np.linspace(lo, hi, 400)
        shown = sorted({d for d in range(1, max_curves + 1)} | {f.degree, f.bic_degree})
        palette = [
            "tab:blue",
            "tab:orange",
            "tab:green",
            "tab:purple",
            "tab:brown",
            "tab:pink",
            "tab:olive",
            "tab:cyan",
            "tab:gray",
            "navy",
            "gold",
        ]
        for d in shown:
            if d > len(f.candidates):
                continue
            c = f.candidates[d - 1]
            style = (
                dict(lw=2.2, color="red")
                if d == f.degree
                else dict(lw=1.0, ls="--" if not c.plausible else "-", color=palette[d % len(palette)])
            )
            label = "degree %d%s%s" % (
                d,
                " (chosen)" if d == f.degree else "",
                " (rejected)" if not c.plausible else "",
            )
            ax.plot(g, f.predict_n(g, degree=d), label=label, **style)
        ax.axvspan(f.angle_max_deg, hi, color="orange", alpha=0.08)
        ax.axvspan(lo, f.angle_min_deg, color="orange", alpha=0.08)
        ax.set_title("finger %s: R^2 %.4f" % (k, f.r2))
        ax.set_xlabel("bend angle (deg)")
        ax.set_ylabel("measured force F_m (N)")
        ax.legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def plot_residuals(fits, data, path):
    """Residual F_m - F_i of the chosen degree against angle, with +- the recommended threshold."""
    keys = _fingers_sorted(fits)
    fig, axes = plt.subplots(1, len(keys), figsize=(4.2 * len(keys), 3.4), squeeze=False)
    for ax, k in zip(axes[0], keys):
        f = fits[k]
        a, y = data[k]
        r = y - f.predict_n(a)
        step = max(1, a.size // 4000)
        ax.plot(a[::step], r[::step], ".", ms=2, color="tab:blue")
        ax.axhline(f.threshold_n, color="red", lw=1, label="threshold %.2f N" % f.threshold_n)
        ax.axhline(-f.threshold_n, color="red", lw=1, ls=":")
        ax.axhline(0, color="k", lw=0.5)
        ax.set_title("finger %s: degree %d, residual %.2f..%.2f N" % (k, f.degree, f.residual_min_n, f.residual_max_n))
        ax.set_xlabel("bend angle (deg)")
        ax.set_ylabel("F_m - F_i (N)")
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def write_fit_plots(fits, data, out_dir):
    """Write bic.png, fits.png and residuals.png into ``out_dir`` (created); return their paths."""
    os.makedirs(out_dir, exist_ok=True)
    return [
        plot_bic(fits, os.path.join(out_dir, "bic.png")),
        plot_fits(fits, data, os.path.join(out_dir, "fits.png")),
        plot_residuals(fits, data, os.path.join(out_dir, "residuals.png")),
    ]
