"""The scenario's profiles as a :class:`~aerialmanip.stack.contract.ReferenceSource`."""

from __future__ import annotations

import dataclasses

import numpy as np

from ..errors import ConfigError
from ..stack.contract import ReferenceSample
from ..stack.layout import pack_reference, pack_rows, reference_size
from .scenario import References


def fill_references(source, times: np.ndarray, n_arm: int) -> np.ndarray:
    """Packed reference rows (len(times), reference_size(n_arm)) of any ReferenceSource.

    Uses the source's vectorised ``fill(times)`` where it has one; otherwise samples
    it at each time.
    """
    fill = getattr(source, "fill", None)
    if fill is not None:
        return fill(times)
    rows = np.zeros((len(times), reference_size(n_arm)))
    for row, t in zip(rows, times):
        pack_reference(source.sample(float(t)), row)
    return rows


class ScenarioReferences:
    """A scenario's reference profiles, sampled at any time (s).

    references : :class:`~aerialmanip.sim.scenario.References`; n_arm : the robot's
    number of arm joints (a missing arm profile holds zero).  joint_names : the arm
    joints' URDF names, which per-joint timelines
    (:class:`~aerialmanip.timelines.JointTimelines`) may use as keys.  robot : how
    errors name the robot (:attr:`~aerialmanip.model.RobotModel.label`).
    """

    fixed = True
    """The profiles are data: sampling ahead of time gives what sampling later would."""

    def __init__(self, references: References, n_arm: int, joint_names=None, robot: str = "the robot"):
        from ..timelines import JointTimelines

        if isinstance(references.arm, JointTimelines):
            names = list(joint_names) if joint_names is not None else [str(i) for i in range(n_arm)]
            references = dataclasses.replace(references, arm=references.arm.bind(names, robot))
        if references.arm is not None and references.arm.dim != n_arm:
            raise ConfigError(f"the arm reference has {references.arm.dim} components, {robot} has {n_arm} arm joints")
        self.references = references
        self.n_arm = n_arm

    def sample(self, t: float) -> ReferenceSample:
        """Every reference profile evaluated at time t (s)."""
        references, n_arm = self.references, self.n_arm
        if references.angular_velocity is None:
            w, dw = np.zeros(3), np.zeros(3)
        else:
            w_derivatives = references.angular_velocity.derivatives(t)
            w, dw = w_derivatives[0], w_derivatives[1]
        if references.arm is None:
            arm = np.zeros((3, n_arm))
        else:
            arm = references.arm.derivatives(t)[:3]
        return ReferenceSample(
            p_W=references.position.derivatives(t),
            yaw=references.yaw.derivatives(t)[:, 0],
            w_B=w,
            dw_B=dw,
            q_arm=arm[0],
            dq_arm=arm[1],
            ddq_arm=arm[2],
        )

    def fill(self, times: np.ndarray) -> np.ndarray:
        """Packed reference rows at each time (:mod:`aerialmanip.stack.layout`): the numbers
        of :meth:`sample`, computed a chunk of ticks at once."""
        references, n, count = self.references, self.n_arm, len(times)
        w = np.zeros((count, 5, 3)) if references.angular_velocity is None else references.angular_velocity.derivatives_many(times)
        arm = np.zeros((count, 3, n)) if references.arm is None or not n else references.arm.derivatives_many(times)[:, :3]
        rows = np.zeros((count, reference_size(n)))
        pack_rows(rows, references.position.derivatives_many(times), references.yaw.derivatives_many(times)[:, :, 0],
                  w[:, 0], w[:, 1], arm)
        return rows
