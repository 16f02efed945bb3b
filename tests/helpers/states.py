"""Random joint states for the model tests."""

from __future__ import annotations

import numpy as np


def random_state(rng: np.random.Generator, params, payload_max: float = 10.0) -> dict:
    """Random joint state over the workspace (joint limits) and payloads 0-10 kg."""
    lim = params.joint_limits
    return {
        "q": rng.uniform(lim[:, 0], lim[:, 1]),
        "qdot": rng.uniform(-2.5, 2.5, params.dof),
        "qddot": rng.uniform(-5, 5, params.dof),
        "payload": float(rng.uniform(0.0, payload_max)),
    }
