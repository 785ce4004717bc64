"""What an :class:`~.identify.Identifier` gives once fitted: effects, model, predictions.

:class:`Results` (a mixin of the Identifier): the added effects with their fitted parameters
(:meth:`~Results.fitted_effects`), what each changes on each channel (``effect_rms_``, a
reduction over the runs), the fitted model (``model_``), its predictions, score and residual
on the runs' fitting grids (brought here from the runs' states once per fit and kept), and
:meth:`~Results.save`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ..library.modelspec import ModelSpec, apply_effects, save_model
from ..states.preparation import PreparedRun
from .parts import _effect_squares, _prediction
from .residuals import compare


class Results:
    """Mixin of :class:`~.identify.Identifier`: its fitted effects, model and predictions."""

    fit_: Any
    candidates_: dict[str, Any]
    _slices: dict[str, slice]
    _counts: dict[str, int]
    _parts: Any
    run_: Any
    cur_robot_: Any
    base_spec: Any
    ratios_: list[Any]
    _fitted: Any
    _kept: Any
    _reduce: Any

    def fitted_effects(self) -> list[dict[str, Any]]:
        """The added effects with their fitted parameters: key, kind, joint, input, params
        (fitted under the physical bounds, :mod:`~.bounds`), theta, std and ``at_bounds``
        (what the unconstrained fit said of each parameter held at its bound)."""
        self._fitted("fitted_effects")
        f = self.fit_
        out = []
        off = 0
        bounds = getattr(f, "bounds", ())
        for key in f.keys:
            c = self.candidates_[key]
            k = self._slices[key].stop - self._slices[key].start
            th, sd = f.theta[off : off + k], f.sd[off : off + k]
            off += k
            out.append(
                {
                    "key": key,
                    "kind": c.kind,
                    "joint": c.joint,
                    "input": c.public_input(),
                    "params": c.physical_params(th, sd),
                    "theta": th,
                    "std": sd,
                    # what the unconstrained fit said where a bound holds a parameter
                    "at_bounds": [w.split(": ", 1)[1] for w in bounds if w.startswith(key + ":")],
                }
            )
        for key, c in getattr(self, "ratio_added_", []):
            out.append(
                {
                    "key": key,
                    "kind": "ratio",
                    "joint": c.joint,
                    "input": c.public_input(),
                    "params": c.physical_params(
                        np.array([c.extra["factor"]]), np.array([c.extra["std"]])
                    ),
                    "theta": np.array([c.extra["factor"]]),
                    "std": np.array([c.extra["std"]]),
                }
            )
        return out

    @property
    def effect_rms_(self) -> dict[str, np.ndarray]:
        """{key: (m,) RMS [channel units] over every run's fitting grid of what each added
        effect (with its fitted parameters) changes on each channel}."""
        self._fitted("effect_rms_")
        effects = [
            (fe["key"], fe["theta"]) for fe in self.fitted_effects() if fe["key"] in self._slices
        ]
        if not effects:
            return {}
        n = max(self._counts["all"], 1)
        return self._kept(
            ("effects", tuple(k for k, _ in effects), b"".join(th.tobytes() for _, th in effects)),
            lambda: {k: np.sqrt(v / n) for k, v in self._reduce(_effect_squares, effects).items()},
        )

    @property
    def model_(self) -> ModelSpec:
        """The fitted model: the robot with every added effect (physically clipped)."""
        objs: list[Any] = []
        for fe in self.fitted_effects():
            if fe["kind"] == "ratio":
                continue
            objs += self.candidates_[fe["key"]].to_effects(fe["theta"])
        base = self.cur_robot_
        ms = apply_effects(base, objs)
        bs = self.base_spec
        ms.efficiencies = tuple(bs.efficiencies) + tuple(ms.efficiencies)
        ms.links = tuple(bs.links) + tuple(ms.links)
        ms.ratios = tuple(bs.ratios) + tuple(self.ratios_)
        return ms

    def predict(self, run: PreparedRun | None = None) -> np.ndarray:
        """Channel torques of the linear fitted model on the fitting grid (N, m) [N·m].

        With another run, the exported :attr:`model_` predicts it on its full grid (T, m).
        """
        self._fitted("predict")
        if run is None or run is self.run_:
            f = self.fit_
            return self._kept(
                ("predict", tuple(f.keys), f.theta.tobytes()),
                lambda: np.concatenate(self._parts.map(_prediction, f.keys, f.theta)),
            )
        return self.model_.predict(run)

    def score(self, run: PreparedRun | None = None) -> dict[str, Any]:
        """:func:`pfva_dyn.diagnose.compare` of the fitted model."""
        self._fitted("score")
        run = self.run_ if run is None else run
        return compare(run, self.predict(run))

    def residual(self) -> np.ndarray:
        """Residual of the current fit on the fitting grid (N, m) [N·m]."""
        self._fitted("residual")
        return self.run_.tau_fit - self.predict()

    def save(self, path: str | Path) -> Path:
        """Save :attr:`model_` (transmission + effects TOML); see :func:`save_model`."""
        self._fitted("save")
        return save_model(path, self.model_)
