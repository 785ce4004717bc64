"""Selection by evidence: significance of a candidate on noise-weighted residuals.

The residual of channel c is whitened by its noise floor (:mod:`~.noise`): e_c = r_c / floor_c.
On the fitting grid a filtered residual carries one independent sample per ``white_step``
grid points (the Nyquist rate of the filter band), so χ²_c = Σ e_c² / white_step is, for a
model that leaves only noise, about the number of independent samples.

A candidate (or the richer of two nested candidates) is **significant** when both

* **held-out**: on at least one channel its held-out improvement Δχ²_c (fitted on the
  training part, evaluated on the held-out part) exceeds the (1 − α) quantile of χ² with k
  degrees of freedom (k: the parameters it adds), and the total held-out χ² improves; and
* **training guard (F-test)**: the training improvement is significant against the
  training residual, F = (Δχ²_train / k) / (χ²_train / (n_train − p)) with p-value < α,
  both sums over the channels the candidate acts on (its columns' channels): the partial
  F-test of its parameters; or both over every channel where that p is the lower (a
  candidate whose refit of shared parameters, the links', also helps the other channels).
  Summed over every channel alone, the residual of the others (an effect still missing
  there, far above their noise floor) diluted the test of an effect on one channel, which
  then stopped a ladder with its largest effects left out.

α defaults to 1e-3. The rule replaces a flat fraction of the summed RMS: an effect of 6σ on a
quiet channel counts like a large one on a loud channel.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = ["significance", "enough_samples", "MIN_FIT_SAMPLES", "GUARD", "RULE"]

#: The overfitting guard used on the training part (reported in the JSON).
GUARD = "F-test on the training part (noise-weighted, effective samples)"
#: The stopping rule (reported in the JSON).
RULE = (
    "held-out improvement per channel relative to its noise floor: Δχ² above the "
    "chi-square (1 − α) quantile for the added parameters, with the training F-test as "
    "overfitting guard"
)


def significance(
    chi2_train_0: np.ndarray,
    chi2_held_0: np.ndarray,
    chi2_train_1: np.ndarray,
    chi2_held_1: np.ndarray,
    k: int,
    n_train: float,
    p_total: int,
    *,
    alpha: float = 1e-3,
    channels: Any = None,
) -> dict[str, Any]:
    """Significance of going from fit 0 to fit 1 (k more parameters).

    Parameters
    ----------
    chi2_train_0, chi2_held_0, chi2_train_1, chi2_held_1 : (m,) arrays
        Noise-weighted sums of squares per channel (χ² units: effective samples).
    k : int
        Parameters added (≥ 1).
    n_train : float
        Effective training samples over all channels.
    p_total : int
        Parameters of fit 1.
    alpha : float
        Significance level.
    channels : sequence of int, optional
        The channels the added parameters act on: the training F-test is also made over
        these (its effective samples ``n_train`` scaled to their share) and the lower p of
        the two kept; default every channel only.

    Returns
    -------
    dict
        ``significant`` (bool), ``held_gain`` (m,) Δχ² per channel, ``held_gain_total``,
        ``threshold`` (χ² quantile), ``best_channel`` (index), ``f``, ``p_value``,
        ``train_gain_total``.
    """
    # scipy.stats' chi2.ppf and f.sf are these special functions (the same numbers) behind
    # argument checks that cost 0.1 ms a call, and the ranking asks for a thousand
    from scipy.special import fdtrc, gammaincinv

    k = max(int(k), 1)
    gain_h = np.asarray(chi2_held_0) - np.asarray(chi2_held_1)
    t0, t1 = np.asarray(chi2_train_0, float), np.asarray(chi2_train_1, float)
    thr = float(2.0 * gammaincinv(k / 2, 1.0 - alpha))  # chi2.ppf(1 - α, k)

    def f_test(on: Any, n: float) -> tuple[float, float, float]:
        gain = float(np.sum(t0[on]) - np.sum(t1[on]))
        s1 = float(np.sum(t1[on]))
        F = (gain / k) / (s1 / max(n - p_total, 1.0)) if s1 > 0 else math.inf
        # f.sf(F, k, dof): 1 at and below the support's start
        p = (float(fdtrc(k, max(n - p_total, 1.0), F)) if F > 0 else 1.0) if math.isfinite(
            F) else 0.0
        return F, p, gain

    F, p, gain_t = f_test(slice(None), n_train)
    if channels is not None and len(channels) and 0 < t1.size:
        on = np.unique(np.asarray(channels, dtype=int))
        if on.size < t1.size:
            got = f_test(on, n_train * on.size / t1.size)
            if got[1] < p:
                F, p = got[0], got[1]
    best = int(np.argmax(gain_h)) if gain_h.size else 0
    sig = bool(gain_h.size and gain_h[best] > thr and float(gain_h.sum()) > 0 and p < alpha)
    return {
        "significant": sig,
        "held_gain": gain_h,
        "held_gain_total": float(gain_h.sum()),
        "threshold": thr,
        "best_channel": best,
        "f": float(F),
        "p_value": p,
        "train_gain_total": gain_t,
        "alpha": alpha,
    }


#: Fewest fitting-grid samples a fit is made from (fewer: a fit of noise, refused).
MIN_FIT_SAMPLES = 10


def enough_samples(run: Any, n_train: int, n_held: int) -> None:
    """Refuse a fit of fewer than :data:`MIN_FIT_SAMPLES` training samples or none held out.

    Parameters
    ----------
    run : PreparedRun
        The run (its ``meta["split"]["held_out"]`` is named in the message).
    n_train, n_held : int
        Fitting-grid samples of the training and held-out parts (over all runs).

    Raises
    ------
    ValueError
        Naming both counts, ``held_out`` and what is expected.
    """
    if n_train >= MIN_FIT_SAMPLES and n_held >= 1:
        return
    split = (run.meta.get("split") or {}) if isinstance(run.meta, dict) else {}
    raise ValueError(
        f"Identifier.fit: the run leaves {n_train} fitting-grid sample(s) to fit "
        f"and {n_held} held out (held_out = {split.get('held_out')}); expected at "
        f"least {MIN_FIT_SAMPLES} to fit and 1 held out: hold out less "
        "(held_out, --held-out) or give a longer run"
    )
