"""What the sensors tell by themselves: encoder resolution and jitter, torque-sensor noise,
and the fusion of PFVA output encoders with the input encoders.

* :func:`encoder_resolution` finds an angle column's quantization step and the std of its
  error (its white level from fourth differences, divided differences at irregular times).
* :func:`raw_noise_std` is a torque sensor's white-noise std (MAD of second differences);
  :func:`supported_noise_std` raises it to what quantized or pre-filtered torques support.
* :func:`fuse_output_encoders` combines a PFVA joint's output encoder ``J.q`` with the input
  encoders: the weighted least-squares estimate of (φ_v, φ_f) given θ = g_v φ_v + g_f φ_f + c
  and each encoder's error std. A joint whose encoders disagree by more than their
  resolutions allow (a ratio error, a slipping belt) is not fused, and says so.

:mod:`~.estimation` uses them (and re-exports them) for the states of a run.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from ..._scratch import drop
from ...model import PFVA, PFVARobot

__all__ = ["JITTER_FACTOR", "encoder_resolution", "raw_noise_std", "supported_noise_std",
           "fuse_output_encoders"]


#: A quantized encoder's fourth-difference error level must exceed ``step/√12`` by this factor
#: to count as jitter beyond its counts (a pure quantization error reads 0.8–1.4x: less on a
#: slow shaft, whose error is not white, more where a very fast smooth motion leaks in).
JITTER_FACTOR = 1.5


def _fourth_differences(x: np.ndarray, t: np.ndarray | None) -> np.ndarray:
    """Fourth (divided) differences of ``x`` normalised to unit gain on white noise: they
    annihilate cubics in time, also at irregular sample times ``t`` [s], where plain
    differences would read the velocity times the timing jitter as noise."""
    if x.size < 9:
        return np.zeros(1)
    if t is None:
        return (x[4:] - 4.0 * x[3:-1] + 6.0 * x[2:-2] - 4.0 * x[1:-3] + x[:-4]) / math.sqrt(70.0)
    T = x.size - 4
    ts = [t[j : j + T] for j in range(5)]
    w = np.ones((5, T))
    for j in range(5):
        for k in range(5):
            if k != j:
                w[j] *= ts[j] - ts[k]
    with np.errstate(divide="ignore", invalid="ignore"):  # repeated time stamps: dropped
        w = 1.0 / w
        d = np.einsum("jt,jt->t", w, np.stack([x[j : j + T] for j in range(5)])) / np.sqrt(
            np.einsum("jt,jt->t", w, w)
        )
    d = d[np.isfinite(d)]
    return d if d.size else np.zeros(1)


def encoder_resolution(x: np.ndarray, t: np.ndarray | None = None) -> dict[str, Any]:
    """Quantization step of an angle column, and the std of its error.

    The white error level is read from fourth differences (divided differences at the sample
    times ``t`` when given): an angle has no jumps, and a smooth motion adds only its fourth
    derivative times dt⁴ to them, negligible even on a fast motor shaft, where second
    differences would read the acceleration times dt² as noise. On a continuous column the
    error std is that level (median-based: MAD); on a quantized one, whose differences take
    a few discrete values, it is ``step/√12`` unless the level (RMS) exceeds that by
    :data:`JITTER_FACTOR`: an encoder that jitters by more than its counts is as noisy as its
    jitter.

    Parameters
    ----------
    x : (T,) array
        Angle samples [rad].
    t : (T,) array, optional
        Their times [s] (default: uniform).

    Returns
    -------
    dict
        ``step`` [rad] (``None`` when the column is not quantized), ``std`` [rad] (the error
        std), ``quantized`` (bool), ``white_std`` [rad] (the fourth-difference level).
    """
    x = np.asarray(x, float)
    d4 = _fourth_differences(x, None if t is None else np.asarray(t, float))

    def unquantized() -> dict[str, Any]:
        noise = 1.4826 * float(np.median(np.abs(d4 - np.median(d4))))
        return {"step": None, "std": noise, "quantized": False, "white_std": noise}

    # quantized: every step is an integer multiple of one count. The smallest steps are one
    # count only when the shaft is ever slow; a fast shaft (a high-reduction VA) moves many
    # counts per sample, so try the divisors q/k of the small-step level as well, and the
    # second differences (integers too, and a few counts where the shaft hardly accelerates).
    for order in (1, 2):
        d = np.abs(np.diff(x, order))
        d = d[d > 0]
        if d.size < 10:
            continue
        q = float(np.quantile(d, 0.01))
        for k in range(1, 65):
            s = q / k
            r = d / s
            if float(np.mean(np.abs(r - np.round(r)) < 0.02)) > 0.95:
                n = np.round(r)
                step = float(np.sum(d) / np.sum(n))  # least squares over all steps
                white = math.sqrt(float(np.mean(d4 * d4)))
                sq = step / math.sqrt(12.0)
                return {
                    "step": step,
                    "std": white if white > JITTER_FACTOR * sq else sq,
                    "quantized": True,
                    "white_std": white,
                }
    return unquantized()


def raw_noise_std(y: np.ndarray | Sequence[np.ndarray]) -> np.ndarray:
    """Robust white-noise std per column from second differences (MAD / √6).

    Smooth signals contribute ``y'' dt²`` (negligible at sensor rates); isolated jumps (Coulomb
    friction reversals) do not move the median. A torque on a grid (a quantized current) that
    moves slowly against its step has second differences that are mostly zero, so the MAD
    reads almost no noise: :func:`supported_noise_std` raises it to the rounding.

    Parameters
    ----------
    y : (T, k) array, or a sequence of k (T,) columns
        The columns need not be stacked (a long run's columns as measured: no (T, k) copy).

    Returns
    -------
    (k,) array
    """
    if isinstance(y, (list, tuple)):
        cols = [np.asarray(c, float) for c in y]
    else:
        a = np.asarray(y, float)
        cols = [a[:, k] for k in range(a.shape[1])]
    out = np.zeros(len(cols))
    if not cols or cols[0].shape[0] < 5:
        return out
    for k, c in enumerate(cols):  # column by column: temporaries of one column, same numbers
        d2 = c[2:] - 2 * c[1:-1] + c[:-2]
        drop(c)  # a mapped column's pages, once read
        med = np.median(d2)
        out[k] = 1.4826 * np.median(np.abs(d2 - med)) / math.sqrt(6.0)
    return out


#: The least white-noise std of a torque column stored already low-passed, as a fraction of
#: the column's standard deviation: its sample-to-sample scatter is the filter's leftovers,
#: not the sensor's noise, and a floor from it (1e-5 N·m on a lab's 2 Hz low pass) makes every
#: candidate look significant. A stated minimum: torque sensors and motor-current torques are
#: seldom better than 0.1 % of the torque range they are used over.
LOW_PASSED_FLOOR = 1e-3


def _few_levels(c: np.ndarray) -> float | None:
    """The smallest step between the values of a column that holds few distinct ones (at
    most a tenth of its samples: a quantized torque that barely moves, whose second
    differences are mostly zero and whose grid :func:`~pfva_dyn.measure.sensor_habits`
    cannot tell), else None."""
    c = np.asarray(c, float)
    u = np.unique(c[np.isfinite(c)])
    if u.size < 2 or u.size > 0.1 * c.size:
        return None
    return float(np.diff(u).min())


def supported_noise_std(
    t: np.ndarray, cols: Sequence[np.ndarray], raw: np.ndarray, habits: Sequence[Any] | None = None
) -> tuple[np.ndarray, list[str | None]]:
    """The torque columns' white-noise stds ``raw`` (k,) (:func:`raw_noise_std`), raised to
    what the data support (:func:`pfva_dyn.measure.sensor_habits` per column, at the raw
    times ``t`` [s]):

    * quantized (values on a grid of step q; or few distinct values, q their smallest
      step): at least q/√12, the rounding's own std;
    * stored already low-passed: at least :data:`LOW_PASSED_FLOOR` of the column's standard
      deviation (its scatter above the corner is the filter's leftovers).

    ``habits``: the columns' :func:`~pfva_dyn.measure.sensor_habits`, when already read.

    Returns
    -------
    std : (k,) array
        [column units].
    words : list of k (str or None)
        What was raised and why (None: the column's own estimate is kept).
    """
    from ...measure import sensor_habits

    out = np.array(raw, float, copy=True)
    words: list[str | None] = [None] * len(cols)
    if not len(cols):
        return out, words
    hs = habits if habits is not None else sensor_habits(
        np.asarray(t, float), np.column_stack([np.asarray(c, float) for c in cols]))
    for k, h in enumerate(hs):
        why = []
        q = h.quantum if h.quantum is not None else _few_levels(cols[k])
        if q is not None and q / math.sqrt(12.0) > out[k]:
            out[k] = q / math.sqrt(12.0)
            why.append(f"the torques sit on a grid of {q:.3g}: at least its "
                       f"rounding, {out[k]:.3g} (step/√12)")
        if h.low_passed:
            c = np.asarray(cols[k], float)
            least = LOW_PASSED_FLOOR * float(np.std(c[np.isfinite(c)]))
            corner = f" at about {h.corner:.2g} Hz" if h.corner is not None else ""
            if least > out[k]:
                why.append(f"the torques look low-passed{corner} before they were stored: "
                           f"their scatter ({out[k]:.2g}) is the filter's leftovers, the floor "
                           f"is at least {100 * LOW_PASSED_FLOOR:g} % of their spread "
                           f"({least:.3g})")
                out[k] = least
            else:
                why.append(f"the torques look low-passed{corner} before they were stored")
        words[k] = "; ".join(why) or None
    return out, words


def fuse_output_encoders(
    phi: np.ndarray,
    theta_meas: np.ndarray,
    robot: PFVARobot,
    sigma_in: np.ndarray,
    sigma_out: np.ndarray,
    *,
    consistency: float = 4.0,
    overwrite_phi: bool = False,
) -> tuple[np.ndarray, np.ndarray, dict[str, Any]]:
    """Fuse PFVA output encoders with the input encoders (weighted least squares).

    For a PFVA joint with input measurements m = (φ_v, φ_f) of covariance Σ = diag(σ_v², σ_f²)
    and an output measurement θ of variance σ_θ², the estimate is
    φ̂ = m + Σ gᵀ (g Σ gᵀ + σ_θ²)⁻¹ (θ − g m − c) with error covariance
    P = Σ − Σ gᵀ (g Σ gᵀ + σ_θ²)⁻¹ g Σ; c is the mean encoder offset.

    Parameters
    ----------
    phi : (T, m) array, or columns (``phi[k]`` reads and ``phi[k] = x`` sets input k: a
        :class:`~.scratch.Columns`, fused in place)
        Input angles from the input encoders [rad].
    theta_meas : (T, n) array, or a sequence of n (T,) columns (None where absent)
        Output-encoder angles [rad]; NaN columns where absent (and for Gear joints).
    robot : PFVARobot
    sigma_in : (m,) array
        Input-encoder error std [rad].
    sigma_out : (n,) array
        Output-encoder error std [rad] (ignored where ``theta_meas`` is NaN).
    consistency : float
        A joint is fused only if the RMS of θ − g m − c is at most this many times the std
        the resolutions predict (otherwise the encoders disagree: see the ``ratio``
        candidate).
    overwrite_phi : bool
        Fuse into ``phi`` itself (a float64 array; no (T, m) copy) and return it.

    Returns
    -------
    phi_fused : (T, m) array (columns: ``phi`` itself)
    cov : (m, m) array
        Angle error covariance after fusion [rad²].
    record : dict
        Per joint: ``fused`` (bool), ``reason``, ``kinematic_rms``, ``expected_rms`` [rad],
        ``theta_std_before`` / ``theta_std_after`` [rad].
    """
    tr = robot.transmission
    # in place: each joint reads and writes only its own inputs' columns (the same numbers)
    if isinstance(phi, np.ndarray):
        out = (
            phi
            if overwrite_phi and phi.dtype == np.float64 and phi.flags.writeable
            else np.array(phi, float, copy=True)
        )

        def get(k: int) -> np.ndarray:
            return out[:, k]

        def put(k: int, x: np.ndarray) -> None:
            out[:, k] = x
    else:  # columns, fused in place
        out, get, put = phi, phi.__getitem__, phi.__setitem__
    cov = np.diag(np.asarray(sigma_in, float) ** 2)
    rec: dict[str, Any] = {}
    for i, j in enumerate(tr.joint_names):
        if not isinstance(tr.specs[j], PFVA):
            continue
        th = theta_meas[:, i] if isinstance(theta_meas, np.ndarray) else theta_meas[i]
        if th is None or not np.all(np.isfinite(th)):
            rec[j] = {"fused": False, "reason": "no output encoder"}
            continue
        ks = np.flatnonzero(tr.input_joint == i)
        g = tr.G[i, ks]
        S = cov[np.ix_(ks, ks)]
        pred = np.column_stack([get(k) for k in ks]) @ g
        e = th - pred
        drop(th)
        c = float(np.mean(e))
        e = e - c
        s_out = float(sigma_out[i])
        var_e = float(g @ S @ g) + s_out**2
        rms = float(np.sqrt(np.mean(e**2)))
        ok = rms <= consistency * math.sqrt(var_e) + 1e-15
        r = {
            "kinematic_rms": rms,
            "expected_rms": math.sqrt(var_e),
            "theta_std_before": math.sqrt(float(g @ S @ g)),
            "encoder_offset": c,
        }
        if not ok:
            r.update(
                fused=False,
                reason=f"encoders disagree: RMS of θ − G φ {rms:.3g} rad "
                f"> {consistency:g} x {math.sqrt(var_e):.3g} rad from their resolutions "
                "(see the ratio candidate)",
                theta_std_after=r["theta_std_before"],
            )
            rec[j] = r
            continue
        K = S @ g / var_e
        for c, k in enumerate(ks):  # φ_k + e K_c: the columns of φ + outer(e, K)
            put(k, get(k) + e * K[c])
        P = S - np.outer(K, g @ S)
        cov[np.ix_(ks, ks)] = P
        r.update(
            fused=True,
            reason="weighted least squares with the input encoders",
            theta_std_after=math.sqrt(max(float(g @ P @ g), 0.0)),
        )
        rec[j] = r
    return out, cov, rec


def _output_encoders(m: Any, robot: PFVARobot) -> np.ndarray:
    """(T, n) output-encoder angles of PFVA joints, NaN where absent; a run without any is a
    read-only all-NaN view (no memory: nothing but the encoder checks reads it)."""
    tr = robot.transmission
    have = [
        (i, j)
        for i, j in enumerate(tr.joint_names)
        if isinstance(tr.specs[j], PFVA) and m.has(f"{j}.q")
    ]
    if not have:
        return _no_encoders(len(m), robot.n)
    theta = np.full((len(m), robot.n), np.nan)
    for i, j in have:
        theta[:, i] = m.channel(f"{j}.q")
    return theta


def _no_encoders(T: int, n: int) -> np.ndarray:
    """(T, n) all-NaN read-only view: no output encoders."""
    return np.broadcast_to(np.float64(np.nan), (T, n))


#: Order of the Butterworth low pass a log's torques are modelled as stored through
#: (:func:`with_sensor`; applied forwards and backwards, like the run's own filter).
SENSOR_ORDER = 2


def sensor_arg(f: Any) -> float:
    """``sensor_lowpass_hz`` checked: 0 (none) or a finite corner > 0 [Hz]."""
    if isinstance(f, bool) or not isinstance(f, (int, float, np.floating, np.integer)):
        raise TypeError(f"prepare: sensor_lowpass_hz = {f!r}; expected a corner in Hz (0: none)")
    if not (np.isfinite(f) and float(f) >= 0.0):
        raise ValueError(f"prepare: sensor_lowpass_hz = {f!r}; expected 0 (no low pass) or "
                         "a finite corner > 0 Hz of the low pass the torques were stored through")
    return float(f)


def with_sensor(sos: Any, corner_hz: float, dt: float, settle_s: float,
                meta: dict[str, Any], samples: int) -> tuple[Any, float]:
    """The filter of a run's predicted columns, and the run's edge [s].

    The filter is the run's torque filter ``sos`` followed by the low pass of corner
    ``corner_hz`` [Hz] the torques were stored through (a Butterworth of order
    :data:`SENSOR_ORDER`, forwards and backwards with the rest), so that a model's prediction
    is filtered as the stored torques were; the torques themselves get ``sos`` only. It is
    recorded in ``meta["sensor_lowpass"]`` (``sections``: the trailing second-order sections
    that are the sensor's, :func:`torque_sos`). The edge is the longer of ``settle_s`` (the
    run's filter's settling length) and the low pass's, that at most a tenth of the run's
    ``samples`` × ``dt``. ``corner_hz`` 0 or no torque filter: ``sos`` and ``settle_s``
    unchanged."""
    if not corner_hz or sos is None:
        return sos, settle_s
    from scipy.signal import butter  # (not estimation.butter_sos: estimation imports this)

    nyq = 0.5 / dt
    if not corner_hz < 0.9 * nyq:
        raise ValueError(f"prepare: sensor_lowpass_hz = {corner_hz:g} Hz; expected below "
                         f"{0.9 * nyq:.4g} Hz (0.9 of the run's Nyquist frequency)")
    s2 = butter(SENSOR_ORDER, corner_hz, btype="low", fs=1.0 / dt, output="sos")
    meta["sensor_lowpass"] = {"corner_hz": float(corner_hz), "order": SENSOR_ORDER,
                              "zero_phase": True, "sections": int(s2.shape[0]),
                              "note": "applied to the predicted columns, not to the torques"}
    # the edges: the slower impulse response settled to 1e-3 of its peak (a 2 Hz low pass
    # starts up over 0.8 s), but at most a tenth of the run at each end (a 0.6 Hz one settles
    # over 2.6 s, most of a short run)
    r = float(np.max(np.abs(np.roots(s2[0, 3:])))) if s2.size else 0.0
    own = math.log(1e-3) / math.log(r) * dt if 0.0 < r < 1.0 else 0.0
    return (np.vstack([np.asarray(sos, float), s2]),
            float(max(settle_s, min(own, 0.1 * samples * dt))))


def torque_sos(run: Any) -> Any:
    """The filter the run's measured torques went through: its columns' filter without the
    sensor's low pass (:func:`with_sensor`)."""
    k = int((run.meta.get("sensor_lowpass") or {}).get("sections", 0))
    return run.sos if run.sos is None or not k else run.sos[:-k]
