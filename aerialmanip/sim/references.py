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


class AdmittanceReferences:
    """A scenario's references with a force task's admittance loop on the position (a
    :class:`~aerialmanip.stack.contract.ReferenceSource`; docs/world.md, "Pushing on a wall").

    inner : the scenario's references.  task : :class:`~aerialmanip.sim.scenario.ForceTask`.
    estimate_W : a callable giving the contact force the robot feels, as the force observer
    estimates it, (3,) N, world frame (m_B F_hat_W of the last tick).  position_W : a
    callable giving the base's position p_WB (3,) m, as the stack measures it.  During the
    task the reference's component along the normal is the base's own plus
    ``compliance (f_commanded - f_estimated)``, ``f_estimated = -estimate_W() . normal_W``
    (the surface pushes back along -normal): the position loop sees an error proportional
    to the force error, and the observer's integral action removes it, so the force
    settles on the command whatever the surface's exact position (the nominal
    reference's other components are kept).
    """

    fixed = False
    """The loop reads the stack's estimate: it cannot be sampled ahead of the ticks."""

    def __init__(self, inner, task, estimate_W, position_W):
        self.inner, self.task, self.estimate_W, self.position_W = inner, task, estimate_W, position_W
        self.n_arm = inner.n_arm
        self._normal = np.array(task.normal_W)

    def estimated_force(self) -> float:
        """The contact force along the task's normal as the observer estimates it, N."""
        return float(-self._normal @ self.estimate_W())

    def sample(self, t: float) -> ReferenceSample:
        sample = self.inner.sample(t)
        commanded = self.task.commanded(t)
        if commanded > 0.0:
            n = self._normal
            p_W = np.array(sample.p_W, dtype=float)
            along = n @ (self.position_W() - p_W[0]) + self.task.compliance * (commanded - self.estimated_force())
            p_W[0] += along * n
            p_W[1:] -= np.outer(p_W[1:] @ n, n)  # no feed-forward along the normal: the loop owns it
            sample = dataclasses.replace(sample, p_W=p_W)
        return sample
