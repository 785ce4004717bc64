"""A prepared run: a measured run on a uniform grid, in robot-input form (:class:`PreparedRun`).

Made by :func:`~.preparation.prepare` (see there for the grid, the filter, the fitting grid
and the split); its fitting-grid torques and the parallel filter of its predictions are here.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..long.scratch import Scratch, mapped, take
from .channels import ChannelMap


@dataclass
class PreparedRun:
    """A measured run on a uniform grid, in robot-input form.

    Attributes
    ----------
    t : (T,) array
        Uniform time [s].
    phi, dphi, ddphi : (T, m) arrays
        Input angles [rad], velocities [rad/s], accelerations [rad/s²] of every robot input
        (kinematic joints included: their measured motion drives the model).
    tau : (T, m_c) array
        Measured torques in channel units [N·m, N] (filtered if ``sos`` is set).
    theta_meas : (T, n) array
        Output-encoder angles of PFVA joints [rad]; NaN columns where absent (a read-only
        all-NaN view, taking no memory, when the run has no output encoder).
    cmap : ChannelMap
    meta : dict
        Measurement meta plus the preparation record (``derivative_filter``,
        ``torque_filter``, ``resample``, ``fit_dt``, ``split``).
    sos : array or None
        The zero-phase low pass applied to the torques (and to be applied to predictions).
    padlen : int
        Padding of that filter [samples].
    fit_index : (N,) int array
        Samples of the decimated fitting grid (edges trimmed).
    train, held : (N,) bool arrays
        Contiguous split of the fitting grid by time (held-out at the end).
    white_step : int
        Further decimation of the fitting grid used by the whiteness test.
    segments : tuple of (start, stop, padlen, sos)
        Independently filtered sample ranges, each with its own filter (an identification
        run and a separate validation run, each on its own uniform grid); empty = one
        segment with ``sos`` and ``padlen``.
    sampling : Sampling or SegmentedSampling or None
        How an irregular run was resampled (:mod:`~.estimation`): predictions are evaluated
        at the raw sample times and resampled alike. ``None`` for a uniform run.

    A long run's ``t``, ``phi``, ``dphi``, ``ddphi``, ``tau`` (and ``theta_meas``) may be
    read-only file mappings (:class:`numpy.memmap`, ``meta["spilled"]``: see :func:`prepare`'s
    ``spill``); they are read like arrays.
    """

    t: np.ndarray
    phi: np.ndarray
    dphi: np.ndarray
    ddphi: np.ndarray
    tau: np.ndarray
    theta_meas: np.ndarray
    cmap: ChannelMap
    meta: dict[str, Any]
    sos: np.ndarray | None
    padlen: int
    fit_index: np.ndarray
    train: np.ndarray
    held: np.ndarray
    white_step: int = 1
    segments: tuple[tuple[int, int, int, Any], ...] = ()
    _cache: dict[str, Any] = field(default_factory=dict, repr=False)
    sampling: Any = None  # estimation.Sampling of an irregular run (parallel resampling)

    @property
    def cphi(self) -> np.ndarray:
        """Input angles of the channels, (T, m_c) [rad]."""
        return self.phi[:, self.cmap.index]

    @property
    def cdphi(self) -> np.ndarray:
        """Input velocities of the channels, (T, m_c) [rad/s]."""
        return self.dphi[:, self.cmap.index]

    @property
    def cddphi(self) -> np.ndarray:
        """Input accelerations of the channels, (T, m_c) [rad/s²]."""
        return self.ddphi[:, self.cmap.index]

    @property
    def channels(self) -> tuple[str, ...]:
        """Residual channel names (measurement torque columns)."""
        return self.cmap.channels

    @property
    def dt(self) -> float:
        """Grid step [s]."""
        return float(self.t[1] - self.t[0])

    def lowpass(self, x: np.ndarray, chunk: int | None = None) -> np.ndarray:
        """Apply the run's torque filter along axis 0 (identity without a filter), segment by
        segment, in time chunks (:func:`~.chunks.lowpass`; ``chunk=0``: each segment whole)."""
        from ..long.chunks import lowpass

        return lowpass(self, x, chunk=chunk)

    def on_grid(
        self, x: np.ndarray, chunk: int | None = None, select: np.ndarray | None = None
    ) -> np.ndarray:
        """Filter like the torques and sample on the fitting grid: (T, ...) → (N, ...)
        (``select``: only those fitting-grid samples, a boolean mask or indices)."""
        from ..long.chunks import lowpass

        fi = np.asarray(self.fit_index)
        return lowpass(self, x, chunk=chunk, rows=fi if select is None else fi[select])

    @property
    def tau_fit(self) -> np.ndarray:
        """Measured torques on the fitting grid, (N, m) [N·m] (a spilled run's kept: read
        from its file once)."""
        if not mapped(self.tau):
            return self.tau[self.fit_index]
        got = self._cache.get("tau_fit")
        if got is None or got[0] is not self.tau:  # (in a file of the run's folder too)
            x = take(self, self.tau, self.fit_index)
            sp = self.meta.get("spilled")
            if sp:
                x = Scratch(sp["folder"]).put("tau_fit", x)
            got = self._cache["tau_fit"] = (self.tau, x)
        return got[1]
