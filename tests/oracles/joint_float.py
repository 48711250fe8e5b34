"""The arm's joint PD law with gravity compensation (eq 3.65 with the sign its own stability
argument needs; docs/errata.md): u = K_p (q_ref - q) + K_d (dq_ref - dq) + g(q)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin


def joint_pd(model, data, Kp, Kd, q, dq_arm, q_ref_arm, dq_ref_arm):
    """Joint torques (n_arm,) N m; ``dq_ref_arm`` None is zero."""
    u = pin.computeGeneralizedGravity(model, data, q)[6:].copy()
    u += Kp * np.subtract(q_ref_arm, q[7:])
    return u - Kd * dq_arm if dq_ref_arm is None else u + Kd * np.subtract(dq_ref_arm, dq_arm)
