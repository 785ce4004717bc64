"""State estimation from every sensor: encoder fusion, smoothing differentiators, a data-driven
cutoff and the filter's settling length.

The differentiation stage of the diagnosis (PySINDy's *differentiation* step):

* the sensors alone (:mod:`~.sensors`, re-exported here): :func:`encoder_resolution` (an
  angle column's quantization step and error std), :func:`raw_noise_std` (torque-sensor
  noise), :func:`fuse_output_encoders` (PFVA output encoders with the input encoders).
* :func:`excitation_bandwidth` and :func:`default_cutoff` pick the low-pass cutoff from the
  measured spectrum: the frequency below which 99 % of the angles' acceleration energy lies
  (the sensor level removed), times ``cutoff_factor``; it depends on the excitation, not on
  the run length or the sensor noise.
* :func:`settling_length` is the time after which the zero-phase filter's impulse response has
  decayed (the edges trimmed from the fitting grid).
* :func:`smooth_derivatives` estimates (φ, dφ, ddφ) with a choice of smoother: the zero-phase
  Butterworth (default; the same filter is applied to the torques and to every prediction),
  ``savgol``, or any kind of the ``derivative`` package (``"derivative:kalman"``,
  ``"derivative:spline"``, ...; PySINDy's differentiators).
* :func:`noise_gains` propagates white angle noise through the chosen smoother (and the torque
  filter) to the fitting grid: the factors the noise floor (:mod:`~.noise`) needs.

Everything is recorded in ``PreparedRun.meta["state_estimation"]``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..._scratch import drop
from ...model import PFVARobot
from .sampling import Sampling as Sampling  # (parallel resampling, re-exported)
from .sampling import SegmentedSampling as SegmentedSampling
from .sampling import sample_states as sample_states
from .sampling import to_run_grid as to_run_grid
from .sensors import encoder_resolution, fuse_output_encoders, raw_noise_std

__all__ = [
    "StateEstimate",
    "encoder_resolution",
    "fuse_output_encoders",
    "excitation_bandwidth",
    "default_cutoff",
    "settling_length",
    "smooth_derivatives",
    "noise_gains",
    "raw_noise_std",
    "estimate_states",
    "SMOOTHERS",
]

#: Smoothers of :func:`smooth_derivatives` (plus ``"derivative:<kind>"`` for every kind of the
#: ``derivative`` package).
SMOOTHERS: tuple[str, ...] = ("butterworth", "savgol")


@dataclass
class StateEstimate:
    """Input angles and their derivatives estimated from every sensor.

    Attributes
    ----------
    phi, dphi, ddphi : (T, m) arrays
        Input angles [rad], velocities [rad/s], accelerations [rad/s²] (input units).
    angle_cov : (m, m) array
        Covariance of the angle errors after fusion [rad²] (block diagonal per joint).
    gains : (3,) array
        Noise gains of the smoother on the fitting grid: a white angle error of unit variance
        per sample gives errors of std ``gains[d]`` in the d-th derivative [1, 1/s, 1/s²].
    cutoff_hz : float
    settling_s : float
        Settling length of the zero-phase filter [s].
    sos : array or None
        Butterworth sections of the smoother (and of the torque filter).
    record : dict
        What was done (resolutions, fusion per joint, cutoff and how it was chosen).
    """

    phi: np.ndarray
    dphi: np.ndarray
    ddphi: np.ndarray
    angle_cov: np.ndarray
    gains: np.ndarray
    cutoff_hz: float
    settling_s: float
    sos: np.ndarray | None
    record: dict[str, Any] = field(default_factory=dict)


# --------------------------------------------------------------------------------------------
# sensors
# --------------------------------------------------------------------------------------------


# --------------------------------------------------------------------------------------------
# spectrum, cutoff, settling
# --------------------------------------------------------------------------------------------


def excitation_bandwidth(
    x: np.ndarray,
    dt: float,
    *,
    noise_std: Any = None,
    energy: float = 0.99,
    snr: float = 10.0,
    contrast: float = 100.0,
) -> float:
    """Top of the excitation band: the frequency below which ``energy`` of the angles'
    acceleration energy lies, the largest over the columns.

    Per column, the periodogram (end-to-end trend removed, Hann window) is weighted by
    (2πf)⁴ (acceleration energy, what the derivative estimate must pass). Only the band
    whose power stands out of the sensor noise counts: it ends at the highest frequency
    above which the spectrum still holds ``snr`` times the *total* noise power (the angle
    error variance ``noise_std²``, or the white level of the spectrum above a quarter of the
    sample rate, whichever is larger), so that the noise, white or not (the quantization of
    a slow motion puts its power into harmonics of the count rate), never makes a band of
    its own. The quantile is taken less one frequency bin (the Hann window spreads a line
    over ±2 bins). An energy quantile does not depend on the run length (a threshold on the
    periodogram does: line power grows with the length, and the leakage of a run that does
    not end where it began reaches far up), nor on the sensor noise below the signal.

    Parameters
    ----------
    x : (T, k) array, or a sequence of k (T,) columns
        Angles [rad] on a uniform grid (columns: not stacked; a mapped column's pages are
        given back once read).
    dt : float
        Step [s].
    noise_std : float or (k,) array, optional
        Angle error std per column [rad] (encoder resolution / √12 after fusion).
    energy : float
        Fraction of the acceleration energy below the band's top.
    snr : float
        Power above the band's top, in units of the total noise power, that still counts
        as signal.

    Returns
    -------
    float
        [Hz]; 0 when nothing stands out.
    """
    if isinstance(x, (list, tuple)):
        cols = [np.asarray(c, float) for c in x]
        K = len(cols)
        T = int(cols[0].shape[0]) if cols else 0
    else:
        a = np.asarray(x, float)
        if a.ndim == 1:
            a = a[:, None]
        T, K = a.shape
        cols = [a[:, k] for k in range(K)]
    if T < 16:
        return 0.0
    sd = np.zeros(K) if noise_std is None else np.broadcast_to(np.asarray(noise_std, float), (K,))
    w = np.hanning(T)

    def power(k: int) -> np.ndarray:
        """Periodogram of column k (one column's temporaries at a time, in place where the
        arithmetic allows: the same numbers)."""
        xk = cols[k]
        xd = np.linspace(xk[0], xk[-1], T)
        np.subtract(xk, xd, out=xd)  # remove the trend: no step at the ends
        drop(xk)
        mean = np.cumsum(xd)[-1] / T  # summed in order, as the mean over all columns was
        xd -= mean
        xd *= w
        p = np.abs(np.fft.rfft(xd))
        return np.square(p, out=p)

    f = np.fft.rfftfreq(T, dt)
    df = float(f[1])
    hi = f > 0.25 / dt
    w4 = (2 * math.pi * f) ** 4
    nb = f.size - 1
    tiny = 1e-300
    width = 51
    from scipy.ndimage import percentile_filter

    best = 0.0
    if not np.any(hi):  # no high band to take the sensor level from
        return best
    for k in range(K):
        p = power(k)
        p[0] = 0.0
        if p.max() <= 0:
            continue
        level = float(np.median(p[hi]))  # white level per bin
        # total noise power in the one-sided periodogram: σ² Σw² per bin over nb bins
        noise = max(level, float(sd[k]) ** 2 * float(w @ w)) * nb
        tail = np.cumsum(p[::-1])[::-1]  # power at and above each frequency
        band = np.flatnonzero(tail >= snr * noise)
        if band.size == 0:
            continue
        top = int(band[-1])
        if top < 1:
            continue
        # the local background (leakage, coloured noise): a low running quantile in log power
        m = min(p.size, top + 1 + width)
        bg = np.full(m, np.inf)  # bin 0 (the mean) is no signal
        bg[1:] = np.exp(percentile_filter(np.log(p[1:m] + tiny), 20, size=width, mode="nearest"))
        bg = bg[: top + 1]
        a = np.where(p[: top + 1] > contrast * bg, p[: top + 1] - bg, 0.0) * w4[: top + 1]
        c = np.cumsum(a)
        if c[-1] <= 0:
            continue
        i = int(np.searchsorted(c, energy * c[-1]))
        fq = float(f[min(i, top)])
        best = max(best, fq - df, float(f[int(np.argmax(a))]))
    return best


def default_cutoff(
    x: np.ndarray,
    dt: float,
    *,
    cutoff_factor: float = 4.0,
    minimum: float = 0.5,
    noise_std: Any = None,
) -> tuple[float, dict[str, Any]]:
    """The default low-pass cutoff: ``cutoff_factor`` times the excitation bandwidth
    (:func:`excitation_bandwidth`), at least ``minimum`` and at most 0.4 of the sample rate;
    10 Hz when nothing stands out of the sensor level.

    Returns
    -------
    (cutoff_hz, record)
        The record says ``excitation_bandwidth_hz`` and how the cutoff was chosen.
    """
    fs = 1.0 / dt
    fb = excitation_bandwidth(x, dt, noise_std=noise_std)
    fc = cutoff_factor * fb if fb > 0 else 10.0
    fc = float(min(max(fc, minimum), 0.4 * fs))
    return fc, {
        "chosen": "from the data",
        "excitation_bandwidth_hz": fb,
        "cutoff_factor": cutoff_factor,
        "rule": f"{cutoff_factor:g} x the frequency below which 99 % of the angles' "
        "acceleration energy lies, in the band that stands out of the angle noise",
    }


def butter_sos(cutoff_hz: float, dt: float, order: int = 4) -> np.ndarray:
    """Butterworth low pass (second-order sections) at ``cutoff_hz`` for step ``dt``."""
    from scipy.signal import butter

    fs = 1.0 / dt
    if not 0 < cutoff_hz < fs / 2:
        raise ValueError(
            f"cutoff_hz must be in (0, {fs / 2:.6g}) Hz (Nyquist at dt = {dt:.6g} "
            f"s), got {cutoff_hz!r}"
        )
    return butter(int(order), cutoff_hz, btype="low", fs=fs, output="sos")


def padlen_for(cutoff_hz: float, dt: float, T: int) -> int:
    """Odd padding of the zero-phase filter: about three cutoff periods."""
    return min(T - 1, max(27, int(math.ceil(3.0 / (cutoff_hz * dt)))))


def settling_length(sos: np.ndarray, dt: float, *, tol: float = 1e-3) -> float:
    """Time after which the filter's impulse response stays below ``tol`` of its peak [s].

    A zero-phase (forward-backward) filter's edge transient lasts this long at each end.
    """
    from scipy.signal import sosfilt

    n = 64
    while True:
        x = np.zeros(n)
        x[0] = 1.0
        h = np.abs(sosfilt(sos, x))
        big = np.flatnonzero(h > tol * h.max())
        if big[-1] < n - n // 4 or n > 2**22:
            return float((big[-1] + 1) * dt)
        n *= 4


# --------------------------------------------------------------------------------------------
# smoothing differentiators
# --------------------------------------------------------------------------------------------


def smooth_derivatives(
    phi: np.ndarray,
    dt: float,
    *,
    method: str = "butterworth",
    cutoff_hz: float,
    options: dict[str, Any] | None = None,
    angles: bool = True,
) -> tuple[np.ndarray | None, np.ndarray, np.ndarray, dict[str, Any]]:
    """Smoothed angles, velocities and accelerations of (T, m) angles.

    Parameters
    ----------
    phi : (T, m) array
    dt : float
    method : str
        ``"butterworth"`` (zero-phase, order 4 per pass, then central differences),
        ``"savgol"`` (window one cutoff period, polyorder 3), or ``"derivative:<kind>"``
        with ``kind`` one of the ``derivative`` package's methods (``kalman``, ``spline``,
        ``spectral``, ``trend_filtered``, ``savitzky_golay``, ``finite_difference``,
        ``kernel``); ``options`` go to that method (the second derivative differentiates the
        first).
    cutoff_hz : float
    options : dict, optional
    angles : bool
        Also return the smoothed angles; ``False``: ``phi_s`` is ``None`` and never formed (a
        (T, m) array less; the derivatives are the same numbers).

    Returns
    -------
    (phi_s, dphi, ddphi, record)
    """
    opt = dict(options or {})
    T = phi.shape[0]
    if method == "butterworth":
        from scipy.signal import sosfiltfilt

        sos = butter_sos(cutoff_hz, dt, int(opt.get("order", 4)))
        pl = padlen_for(cutoff_hz, dt, T)
        # column by column (one column's temporaries at a time; the same numbers)
        qf = np.empty(np.shape(phi)) if angles else None
        dq, ddq = np.empty(np.shape(phi)), np.empty(np.shape(phi))
        for k in range(np.shape(phi)[1]):
            f = sosfiltfilt(sos, phi[:, k], padtype="odd", padlen=pl)
            if qf is not None:
                qf[:, k] = f
            d = np.gradient(f, dt, edge_order=2)
            dq[:, k] = d
            ddq[:, k] = np.gradient(d, dt, edge_order=2)
            del f, d
        rec = {
            "method": "butterworth",
            "cutoff_hz": float(cutoff_hz),
            "order": int(opt.get("order", 4)),
            "zero_phase": True,
            "padtype": "odd",
            "padlen": pl,
            "differentiation": "central differences (np.gradient)",
            "implementation": "scipy.signal.butter(output='sos') + sosfiltfilt on q",
        }
        return qf, dq, ddq, rec
    if method == "savgol":
        from scipy.signal import savgol_filter

        po = int(opt.get("polyorder", 3))
        w = int(opt.get("window", round(1.0 / (dt * cutoff_hz))))
        w = max(w + (w % 2 == 0), po + 2 + (po % 2 == 1))
        kw = {"window_length": w, "polyorder": po, "delta": dt, "axis": 0, "mode": "interp"}
        rec = {
            "method": "savgol",
            "window": w,
            "polyorder": po,
            "cutoff_hz": float(cutoff_hz),
            "implementation": "scipy.signal.savgol_filter(deriv=0, 1, 2)",
        }
        return (
            savgol_filter(phi, deriv=0, **kw) if angles else None,
            savgol_filter(phi, deriv=1, **kw),
            savgol_filter(phi, deriv=2, **kw),
            rec,
        )
    if method.startswith("derivative:"):
        import derivative

        kind = method.split(":", 1)[1]
        if kind not in derivative.methods:
            raise ValueError(
                f"smoother {method!r}: the derivative package has no kind "
                f"{kind!r}; kinds are {sorted(derivative.methods)}"
            )
        if kind == "savitzky_golay" and not opt:
            opt = {"left": 0.5 / cutoff_hz, "right": 0.5 / cutoff_hz, "order": 3}
        elif kind == "kalman" and not opt:
            opt = {"alpha": (2 * math.pi * cutoff_hz) ** -4 * 1e-2}
        t = np.arange(T) * dt
        qf = derivative.smooth_x(phi, t, kind=kind, axis=0, **opt) if angles else None
        dq = derivative.dxdt(phi, t, kind=kind, axis=0, **opt)
        ddq = derivative.dxdt(dq, t, kind=kind, axis=0, **opt)
        rec = {
            "method": method,
            "options": {
                k: (v if isinstance(v, (int, float, str)) else repr(v)) for k, v in opt.items()
            },
            "cutoff_hz": float(cutoff_hz),
            "implementation": f"derivative.dxdt(kind={kind!r}) twice",
        }
        return (None if qf is None else np.asarray(qf)), np.asarray(dq), np.asarray(ddq), rec
    raise ValueError(
        f"smoother must be one of {list(SMOOTHERS)} or 'derivative:<kind>', got {method!r}"
    )


def _noise_paths(
    dt: float,
    *,
    method: str,
    cutoff_hz: float,
    torque_sos: np.ndarray | None,
    torque_padlen: int,
    options: dict[str, Any] | None,
    length: int,
) -> tuple[list[np.ndarray], bool]:
    """White angle noise of unit std through each path to the residual: the angle itself, the
    smoother's first and second derivatives, each then through the torque filter (the angles
    are not smoothed: only the torque filter acts on them). For a linear smoother the input
    is a unit impulse at the middle of ``length`` samples (the responses are the impulse
    responses), else one white-noise realisation. Returns the three (length,) responses and
    whether they are impulse responses."""
    linear = method in ("butterworth", "savgol")
    L = int(length)
    if linear:
        x = np.zeros((L, 1))
        x[L // 2] = 1.0
    else:
        x = np.random.default_rng(0).normal(size=(L, 1))
    _, b, c, _ = smooth_derivatives(
        x, dt, method=method, cutoff_hz=cutoff_hz, options=options, angles=False
    )
    out = []
    for y in (x, b, c):
        if torque_sos is not None:
            from scipy.signal import sosfiltfilt

            y = sosfiltfilt(torque_sos, y, axis=0, padtype="odd", padlen=min(torque_padlen, L - 1))
        out.append(np.asarray(y)[:, 0])
    return out, linear


def noise_gains(
    dt: float,
    *,
    method: str,
    cutoff_hz: float,
    torque_sos: np.ndarray | None,
    torque_padlen: int,
    options: dict[str, Any] | None = None,
    length: int = 4001,
) -> np.ndarray:
    """Std of the (φ, dφ, ddφ) errors, filtered like the torques, for white angle noise of
    unit std per sample: (3,) [1, 1/s, 1/s²].

    ``gains[0]`` is also the torque filter's own gain for white torque-sensor noise (the
    angles are not smoothed; only the torque filter acts on them).

    Exact for the linear smoothers (the impulse response's norm), empirical (a white-noise
    realisation) for the others.
    """
    ys, linear = _noise_paths(
        dt,
        method=method,
        cutoff_hz=cutoff_hz,
        torque_sos=torque_sos,
        torque_padlen=torque_padlen,
        options=options,
        length=length,
    )
    if linear:
        return np.array([float(np.sqrt(np.sum(y**2))) for y in ys])
    L = int(length)
    s = slice(L // 8, L - L // 8)
    return np.array([float(np.std(y[s])) for y in ys])


def noise_autocorrelations(
    dt: float,
    *,
    method: str,
    cutoff_hz: float,
    torque_sos: np.ndarray | None,
    lag: int,
    max_lag: int,
    options: dict[str, Any] | None = None,
) -> np.ndarray:
    """Autocorrelation of white noise through each path to the residual, at lags ``k·lag``
    samples (k = 0..``max_lag``): (3, max_lag + 1).

    Rows: torque-sensor noise through the torque filter (and angle noise, which only that
    filter acts on), angle noise through the smoother's first derivative and the torque
    filter, and through its second derivative and the torque filter. A residual that is pure
    noise has the autocorrelation of their mixture (:func:`pfva_dyn.diagnose.noise.noise_floor`
    weighs the rows by each path's share of the floor), which is what the whiteness test
    compares with: a zero-phase low pass sampled at the Nyquist rate of its band is not white
    (lag 1 is about +0.1 for a 4th-order Butterworth), and the second-derivative noise peaks
    near the cutoff.

    Exact for the linear smoothers (autocorrelation of the impulse response), empirical (a
    white-noise realisation) for the others.
    """
    lag = max(1, int(lag))
    L = int(max(4001, 2 * lag * max_lag + 1))
    if torque_sos is not None:
        L = max(L, 2 * int(6.0 * settling_length(torque_sos, dt) / dt) + 1)
    L += 1 - L % 2
    linear = method in ("butterworth", "savgol")
    n = L if linear else 4 * L
    pad = 3 * (2 * len(torque_sos) + 1) if torque_sos is not None else 0
    ys, _ = _noise_paths(
        dt,
        method=method,
        cutoff_hz=cutoff_hz,
        torque_sos=torque_sos,
        torque_padlen=pad,
        options=options,
        length=n,
    )
    out = np.zeros((3, max_lag + 1))
    for row, y in enumerate(ys):
        if not linear:
            y = y[y.size // 8 : y.size - y.size // 8] - np.mean(y)
        d = float(y @ y)
        if d == 0:
            out[row, 0] = 1.0
            continue
        for k in range(max_lag + 1):
            sh = k * lag
            out[row, k] = float(y[: y.size - sh] @ y[sh:]) / d if sh < y.size else 0.0
    return out


# --------------------------------------------------------------------------------------------
# everything
# --------------------------------------------------------------------------------------------


def estimate_states(
    q_cols: Any,
    theta_meas: Any,
    robot: PFVARobot,
    dt: float,
    *,
    angle_scale: np.ndarray,
    angle_offset: np.ndarray,
    cutoff_hz: float | None = None,
    method: str = "butterworth",
    options: dict[str, Any] | None = None,
    fuse: bool = True,
    filter_torque: bool = True,
    q_raw: Any = None,
    theta_raw: Any = None,
    t_raw: np.ndarray | None = None,
    overwrite_input: bool = False,
    scratch: Any = None,
    used: Any = None,
) -> StateEstimate:
    """Input angles and derivatives from the input encoders and, where present, the output
    encoders.

    Every step works column by column (an input's angle, a joint's encoders), so that a long
    run is estimated with a few columns in memory at a time (``scratch``).

    Parameters
    ----------
    q_cols : (T, m) array, or a sequence of m (T,) columns
        Input angle columns as measured (``J.va.q``, ``J.fa.q``; joint side ``J.q`` for a
        Gear joint) [rad].
    theta_meas : (T, n) array, or a sequence of n (T,) columns (None where absent)
        Output-encoder angles of PFVA joints [rad], NaN where absent.
    robot : PFVARobot
    dt : float
        Uniform step [s].
    angle_scale, angle_offset : (m,) arrays
        φ = (q_col − offset) · scale (see :class:`~.states.ChannelMap`).
    cutoff_hz : float, optional
        Default: :func:`default_cutoff` of the angles.
    method : str
        Smoother (:func:`smooth_derivatives`, applied column by column).
    options : dict, optional
        Smoother options.
    fuse : bool
        Fuse output encoders (:func:`fuse_output_encoders`).
    filter_torque : bool
        Whether the torques get the Butterworth filter (for the noise gains).
    q_raw, theta_raw : arrays or column sequences, optional
        The same columns as measured, before resampling: resolutions are read there
        (interpolation hides the quantization step).
    t_raw : (T_raw,) array, optional
        The times of ``q_raw`` [s] when they are not uniform (the encoders' white error
        level is read from divided differences at these times).
    overwrite_input : bool
        ``q_cols`` (a float64 (T, m) array) may be overwritten by the angles φ (no (T, m) copy
        of a long run's angles; ``q_raw`` may be ``q_cols`` itself: the resolutions are read
        first).
    scratch : :class:`~.scratch.Scratch`, optional
        Make φ, dφ, ddφ column by column in its files (:class:`~.scratch.Columns`): the
        results are read-only file mappings, the same numbers.
    used : callable k -> None, optional
        Called once input column k of ``q_cols`` has been read for the last time (the caller
        may drop it).

    Returns
    -------
    StateEstimate
    """
    from ..long.scratch import Columns

    def columns(x: Any) -> list[Any]:
        if isinstance(x, np.ndarray):
            return [x[:, k] for k in range(x.shape[1])]
        return list(x)

    qc = columns(q_cols)
    m = len(qc)
    T = (
        int(np.shape(q_cols)[0])
        if isinstance(q_cols, np.ndarray)
        else int(np.shape(qc[0])[0])
        if qc
        else 0
    )
    qr = qc if q_raw is None else columns(q_raw)
    th = columns(theta_meas)
    thr = th if theta_raw is None else columns(theta_raw)
    tr_ = None if q_raw is None else t_raw  # the raw samples' times (irregular runs)
    res_in = []
    for k in range(m):
        res_in.append(encoder_resolution(qr[k], tr_))
        drop(qr[k])
    sig_in = np.array([r["std"] for r in res_in]) * np.abs(angle_scale)
    n = len(th)
    res_out: list[dict[str, Any] | None] = []
    for i in range(n):
        c = thr[i]
        res_out.append(
            encoder_resolution(c, tr_) if c is not None and np.all(np.isfinite(c)) else None
        )
        drop(c)
    sig_out = np.array([r["std"] if r else np.nan for r in res_out])
    # φ = (q − offset) · scale, column by column (into q itself when it may be overwritten)
    own = (
        overwrite_input
        and isinstance(q_cols, np.ndarray)
        and q_cols.dtype == np.float64
        and q_cols.flags.writeable
        and scratch is None
    )
    phi = Columns(T, m, scratch, "phi", into=q_cols if own else None)
    for k in range(m):
        x = np.subtract(qc[k], angle_offset[k])
        x *= angle_scale[k]
        drop(qc[k])  # a mapped column's pages, once read
        qc[k] = None  # (a view of q_cols stays valid: φ_k is written over it)
        phi[k] = x
        del x
        if used is not None:
            used(k)
    rec: dict[str, Any] = {
        # one naming of inputs: ``J.joint`` for a single-input joint (never ``J.motor``)
        "input_encoders": {
            (name[: -len(".motor")] + ".joint" if name.endswith(".motor") else name): r
            for name, r in zip(robot.transmission.input_names, res_in)
        },
        "output_encoders": {
            j: r for j, r in zip(robot.transmission.joint_names, res_out) if r is not None
        },
    }
    if fuse and np.any(np.isfinite(sig_out)):
        _, cov, frec = fuse_output_encoders(phi, th, robot, sig_in, sig_out)  # in place
        rec["fusion"] = frec
    else:
        cov = np.diag(sig_in**2)
        rec["fusion"] = {"note": "no output encoders" if fuse else "fusion switched off"}
    phis = [phi[k] for k in range(m)]
    # the data's cutoff is recorded even when one is given (``default_hz``: what a cutoff
    # chosen for prediction starts from, :func:`~.selection.merit.choose_cutoff`)
    default_hz, crec = default_cutoff(phis, dt, noise_std=np.sqrt(np.diag(cov)))
    crec["default_hz"] = default_hz
    if cutoff_hz is None:
        cutoff_hz = default_hz
    else:
        crec = {"chosen": "given", "default_hz": default_hz}
    cutoff_hz = float(cutoff_hz)
    sos = butter_sos(cutoff_hz, dt)
    settle = settling_length(sos, dt)
    dph, ddph = Columns(T, m, scratch, "dphi"), Columns(T, m, scratch, "ddphi")
    srec: dict[str, Any] = {}
    for k in range(m):  # column by column (the smoothers treat columns alike)
        _, d, dd, srec = smooth_derivatives(
            phis[k][:, None], dt, method=method, cutoff_hz=cutoff_hz, options=options, angles=False
        )
        drop(phis[k])
        dph[k], ddph[k] = d[:, 0], dd[:, 0]
        del d, dd
    if m == 0:
        srec = smooth_derivatives(
            np.zeros((T, 0)), dt, method=method, cutoff_hz=cutoff_hz, options=options, angles=False
        )[3]
    del phis
    gains = noise_gains(
        dt,
        method=method,
        cutoff_hz=cutoff_hz,
        torque_sos=sos if filter_torque else None,
        torque_padlen=padlen_for(cutoff_hz, dt, T),
        options=options,
    )
    raw_g = noise_gains(
        dt, method=method, cutoff_hz=cutoff_hz, torque_sos=None, torque_padlen=0, options=options
    )
    rec["velocity_std"] = (np.sqrt(np.diag(cov)) * raw_g[1]).tolist()
    rec.update(
        cutoff=dict(crec, cutoff_hz=cutoff_hz),
        smoother=srec,
        settling_s=settle,
        noise_gains={"angle": gains[0], "velocity": gains[1], "acceleration": gains[2]},
    )
    # angles stay unsmoothed (fused where possible): the torque filter smooths predictions
    return StateEstimate(
        phi.array(), dph.array(), ddph.array(), cov, gains, cutoff_hz, settle, sos, rec
    )
