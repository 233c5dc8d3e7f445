"""A Pinocchio model of revolute-Z joints as one flat float64 array for a C++ kernel.

The layout is the one ``model_from_arrays.hpp`` (next to this file) reads back into a
``pinocchio::Model``: a header [nj, gravity (3)], then per joint [parent, placement rotation
(9, row-major), translation (3), mass, centre of mass (3), rotational inertia about the centre of
mass (9, row-major), armature].
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

HEADER = 4
PER_JOINT = 1 + 9 + 3 + 1 + 3 + 9 + 1
INCLUDE_DIR = Path(__file__).resolve().parent  # -I for model_from_arrays.hpp


def model_arrays(model) -> np.ndarray:
    """The flat array of a ``pin.Model`` whose joints are all revolute about z (as
    :func:`cosim.robot.pinocchio_model` builds them)."""
    nj = model.njoints - 1
    for j in range(1, nj + 1):
        if model.joints[j].shortname() != "JointModelRZ":
            raise ValueError(f"model_arrays: joint {j} ({model.names[j]}) is "
                             f"{model.joints[j].shortname()}; expected JointModelRZ")
    out = np.empty(HEADER + nj * PER_JOINT)
    out[0] = nj
    out[1:4] = model.gravity.linear
    armature = np.asarray(model.armature, dtype=float)
    for j in range(1, nj + 1):
        placement, inertia = model.jointPlacements[j], model.inertias[j]
        row = out[HEADER + (j - 1) * PER_JOINT:HEADER + j * PER_JOINT]
        row[0] = model.parents[j]
        row[1:10] = placement.rotation.ravel()
        row[10:13] = placement.translation
        row[13] = inertia.mass
        row[14:17] = inertia.lever
        row[17:26] = inertia.inertia.ravel()
        row[26] = armature[j - 1]
    return out
