"""A model with effects applied (ModelSpec), saved to and loaded from TOML."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from ...model import PFVA, Gear, PFVARobot, Transmission, apply_link_effects
from ...model import effects as fx
from ...model.effects import RatioError
from ..states.preparation import PreparedRun

_LINK_KINDS = fx.LINK_KINDS


def _apply_ratio(tr: Transmission, e: RatioError) -> Transmission:
    s = tr.specs[e.joint]
    if isinstance(s, PFVA):
        ins = getattr(s, e.input)
        new = replace(s, **{e.input: replace(ins, backend_ratio=ins.backend_ratio * e.factor)})
        return tr.replace(e.joint, new)
    assert isinstance(s, Gear)
    return tr.replace(e.joint, reduction=s.reduction / e.factor)


def apply_effects(robot: PFVARobot, effects: Iterable[Any]) -> ModelSpec:
    """A model with effects added: torque effects into ``robot.effects``, efficiencies kept
    aside, payloads and inertial changes applied to the link model, ratios to the
    transmission.

    Parameters
    ----------
    robot : PFVARobot
    effects : iterable
        :mod:`pfva_dyn.model.effects` objects, :class:`Offset`, :class:`Payload`,
        :class:`InertialDelta`, :class:`RatioError`.

    Returns
    -------
    ModelSpec
    """
    torque, eff, links, ratios, gains, inertias = [], [], [], [], [], []
    for e in effects:
        k = e.kind
        if k == "efficiency":
            eff.append(e)
        elif k == "torque_gain":
            gains.append(e)
        elif k in _LINK_KINDS:
            links.append(e)
        elif k == "ratio":
            ratios.append(e)
        elif k == "input_inertia":
            inertias.append(e)
        else:
            torque.append(e)
    model, links = apply_link_effects(robot.model, links)
    tr = robot.transmission
    for e in ratios:
        tr = _apply_ratio(tr, e)
    for e in inertias:
        tr = e.apply(tr)
    rob = PFVARobot(
        model,
        tr,
        effects=tuple(robot.effects) + tuple(torque),
        name=robot.name,
        urdf_path=robot.urdf_path,
        tool_frame=robot.tool_frame,
        package_dirs=robot.package_dirs,
    )
    return ModelSpec(rob, tuple(eff), tuple(links), tuple(ratios), tuple(gains), tuple(inertias))


@dataclass
class ModelSpec:
    """A complete model: robot (links, transmission, torque effects) plus efficiencies.

    Attributes
    ----------
    robot : PFVARobot
    efficiencies : tuple of pfva_dyn.model.effects.Efficiency
        Power-flow efficiencies applied to the transmitted torque of their inputs.
    links : tuple of Payload / InertialDelta
        Link-model changes already applied to ``robot.model`` (kept for saving).
    ratios : tuple of RatioError
        Ratio changes already applied to ``robot.transmission`` (kept for reporting).
    gains : tuple of TorqueGain
        Gains of the inputs' torque readings (:class:`~pfva_dyn.model.effects.TorqueGain`):
        what an input is predicted to read, not its dynamics.
    inertias : tuple of InputInertia
        Inputs' inertia changes already applied to ``robot.transmission`` (kept for
        reporting; the saved transmission carries them).
    """

    robot: PFVARobot
    efficiencies: tuple[Any, ...] = ()
    links: tuple[Any, ...] = ()
    ratios: tuple[Any, ...] = ()
    gains: tuple[Any, ...] = ()
    inertias: tuple[Any, ...] = ()

    @property
    def effects(self) -> list[Any]:
        """Everything beyond the transmission, in saving order."""
        return (list(self.robot.effects) + list(self.efficiencies) + list(self.links)
                + list(self.gains))

    def predict_inputs(self, phi: np.ndarray, dphi: np.ndarray, ddphi: np.ndarray) -> np.ndarray:
        """Input torques Γ (T, m) [N·m] as read, for input motions (T, m) along a run (rows
        consecutive samples in time order: a Coulomb friction's presliding follows them):
        lossless inverse dynamics of the robot with the efficiencies as
        :class:`~pfva_dyn.model.effects.Efficiency` effects on what each input transmits, and
        the torque readings' gains on it likewise (in both power-flow directions)."""
        from ...dynamics import inverse_dynamics

        return inverse_dynamics(self.prediction_robot(), phi, dphi, ddphi, series=True)

    def prediction_robot(self) -> PFVARobot:
        """The robot whose lossless inverse dynamics is :meth:`predict_inputs`: the robot with
        the efficiencies and the torque readings' gains as effects on what each input
        transmits."""
        effs = tuple(self.efficiencies) + tuple(_ReadingGain.of(g) for g in self.gains)
        return self.robot.with_effects(effs) if effs else self.robot

    def predict(self, run: PreparedRun) -> np.ndarray:
        """Channel torques (T, m_c) [N·m] for a prepared run (full grid, unfiltered).

        An irregularly sampled run is predicted at its raw sample times and interpolated
        onto the grid like the data (:class:`~.estimation.Sampling`)."""
        from ..states.estimation import sample_states, to_run_grid

        return run.cmap.to_channels(to_run_grid(run, self.predict_inputs(*sample_states(run))))


@dataclass(frozen=True)
class _ReadingGain(fx.Efficiency):
    """A torque reading's gain g applied like an efficiency on what the input transmits
    (× g in both power-flow directions: 1/η_forward = η_backdrive = g), for prediction only:
    not a loss, so not bounded by 1 (never given to a simulation)."""

    def __post_init__(self) -> None:   # (no efficiency bounds: see the class docstring)
        pass

    @classmethod
    def of(cls, g: Any) -> _ReadingGain:
        return cls(g.joint, g.input, 1.0 / float(g.gain), float(g.gain))


# --------------------------------------------------------------------------------------------
# saving and loading
# --------------------------------------------------------------------------------------------


def save_model(path: str | Path, model: ModelSpec) -> Path:
    """Write the model's transmission and effects to a TOML spec.

    The file is :func:`~pfva_dyn.model.spec.write_toml` format: ``[joints.*]`` plus ``[[effects]]``;
    efficiencies, offsets, payloads and inertial changes are ``[[effects]]`` entries of kinds
    ``efficiency``, ``offset``, ``payload`` and ``inertial``. Read it back with
    :func:`load_model` (``spec.read_toml`` knows only the kinds of :mod:`pfva_dyn.model.effects`).
    """
    from ..._atomic import check_writable
    from ...model.spec import write_toml

    check_writable(path, what="model file")  # the user's path named, before any work
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    return write_toml(path, model.robot.transmission, model.effects)


def load_model(path: str | Path, robot: PFVARobot) -> ModelSpec:
    """Read a spec written by :func:`save_model` (or any transmission spec) for a robot.

    Parameters
    ----------
    path : path
        TOML spec.
    robot : PFVARobot
        The robot whose links the spec refers to (its transmission and effects are replaced
        by the spec's; payloads and inertial changes are applied to its link model).

    Returns
    -------
    ModelSpec
    """
    from ...model.spec import read_toml

    tr, effects = read_toml(path, list(robot.joint_names))
    base = PFVARobot(
        robot.model,
        tr,
        name=robot.name,
        urdf_path=robot.urdf_path,
        tool_frame=robot.tool_frame,
        package_dirs=robot.package_dirs,
    )
    # ratio entries are a record: the saved transmission already carries them (an input's
    # inertia is not saved as an entry: one given by hand is applied)
    return apply_effects(base, [e for e in effects if e.kind != "ratio"])
