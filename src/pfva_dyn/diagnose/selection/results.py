"""What an :class:`~.identify.Identifier` gives once fitted: effects, model, predictions.

:class:`Results` (a mixin of the Identifier): the added effects with their fitted parameters
(:meth:`~Results.fitted_effects`), what each changes on each channel (``effect_rms_``, a
reduction over the runs), the fitted model (``model_``), its predictions, score and residual
on the runs' fitting grids (brought here from the runs' states once per fit and kept), and
:meth:`~Results.save`.
"""

from __future__ import annotations

import warnings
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
        """The fitted model: the robot with every added effect (physically clipped).

        The link-level effects are made physically consistent together
        (:func:`_consistent_links`): the inertial groups' fitted changes are summed with the
        payloads on the links, and the links' parameters are projected once, so the saved
        model predicts what the fit predicts wherever a consistent set can."""
        objs: list[Any] = []
        groups: list[tuple[Any, np.ndarray]] = []
        for fe in self.fitted_effects():
            if fe["kind"] == "ratio":
                continue
            c = self.candidates_[fe["key"]]
            if c.kind == "inertial" and "H" in c.extra:
                groups.append((c, np.asarray(fe["theta"], float)))
                continue
            objs += c.to_effects(fe["theta"])
        base = self.cur_robot_
        if groups:  # (the same fit, e.g. the final rung saved after judging it: no new search)
            objs += _consistent_links(base, objs, groups, self.__dict__.setdefault(
                "_export_starts", {}))
        ms = apply_effects(base, objs)
        bs = self.base_spec
        ms.efficiencies = tuple(bs.efficiencies) + tuple(ms.efficiencies)
        ms.links = tuple(bs.links) + tuple(ms.links)
        ms.ratios = tuple(bs.ratios) + tuple(self.ratios_)
        ms.gains = _gains(bs.gains, ms.gains)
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


def _gains(base: Any, fitted: Any) -> tuple[Any, ...]:
    """The torque readings' gains of the base model and of the fit, one per input (the fit's
    on top of the base's: their product)."""
    from dataclasses import replace

    out: dict[tuple[str, str], Any] = {}
    for g in list(base) + list(fitted):
        k = (g.joint, g.input)
        out[k] = replace(out[k], gain=out[k].gain * g.gain) if k in out else g
    return tuple(out.values())


def _consistent_links(robot: Any, objs: list[Any], groups: list[tuple[Any, np.ndarray]],
                      starts: dict[Any, Any] | None = None) -> list[Any]:
    """The inertial groups' changes as one physically consistent set of
    :class:`~pfva_dyn.model.effects.InertialDelta` (one per link that changes).

    Each group's fitted change of the full link parameters is summed and added to the links
    with the payloads of ``objs`` on them; the sum is projected once, tied to the links as
    given (the payloads are fitted too, not a reference)
    (:func:`~pfva_dyn.diagnose.consistent_link_parameters`, nearest in predicted torque,
    tied to the reference). Projecting group by group and summing the projections would
    count the reference's own projection once per group and move each group along
    directions that only the others' changes made invisible.

    ``starts`` (the Identifier's, kept across calls): per set of links, the last fit and its
    result: the same fit gives the same result without a search (the projection is the
    unique minimum of a convex problem, so it does not depend on what was solved before)."""
    from ...model import apply_link_effects
    from ...model.effects import InertialDelta
    from ..library.export import consistent_link_parameters

    c0 = groups[0][0]
    names = list(c0.extra["link_joints"])
    model, _ = apply_link_effects(robot.model, [o for o in objs if o.kind in ("payload",
                                                                          "inertial")])
    ids = [model.getJointId(j) for j in names]
    # the links with the payloads on them (what the changes add to), and the links as given
    # (what the unidentifiable part is tied to: not the payloads, which are fitted too)
    base = np.concatenate([model.inertias[i].toDynamicParameters() for i in ids])
    ref = np.concatenate([robot.model.inertias[i].toDynamicParameters() for i in ids])
    delta = np.zeros(base.size)
    for c, th in groups:
        full = np.zeros(c.extra["n_full"])
        full[c.extra["full_index"]] = th
        delta += full
    key = (tuple(names), ref.tobytes())
    starts = {} if starts is None else starts
    fit = base + delta
    last = starts.get(key)
    if last is not None and last[0] == fit.tobytes():   # the same fit: the same model
        pi, info, said = last[1], dict(last[2]), last[3]
    else:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            pi, info = consistent_link_parameters(fit, c0.extra["H"], reference=ref,
                                                  names=names)
        said = [str(w.message) for w in caught]
        starts[key] = (fit.tobytes(), pi, dict(info), said)
    for msg in said:   # (again for the same model: the ladder's trial exports are silenced)
        warnings.warn(msg, UserWarning, stacklevel=3)
    notes = []
    if info["moved"]:
        notes.append(f"link parameters made physically consistent (torque change RMS "
                     f"{info['torque_change_rms']:.3g} N·m)")
    if not info["consistent"]:
        notes.append("no physically consistent link parameters found near the fit; exported "
                     "as fitted")
    for c, _ in groups:   # what the report says of each group (kinds.Candidate.to_effects')
        c.extra["consistency"] = info
        if notes:
            c.extra["clipped"] = notes
        else:
            c.extra.pop("clipped", None)
    d = pi - base
    return [InertialDelta(names[i], tuple(float(x) for x in d[10 * i : 10 * i + 10]))
            for i in range(len(names)) if np.any(d[10 * i : 10 * i + 10])]

