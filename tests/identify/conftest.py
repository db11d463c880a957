"""The identification case the identify tests and the FIGAROH peer test share."""

import numpy as np
import pytest

import optdesign
from optdesign._synthetic_measurements import perturbed_robot


@pytest.fixture(scope="module")
def ur5_case():
    """A perturbed UR5 seen 1 m and 40 deg away with 20 um noise: (model, truth, q, y, q_held, y_held)."""
    model = optdesign.load_example("ur5")
    truth = perturbed_robot(model, seed=11, device_xyz_m=(0.8, -0.6, 0.3), device_rpy_deg=(15, -10, 40))
    rng = np.random.default_rng(3)
    q, qh = model.random_poses(30, rng), model.random_poses(200, rng)
    return model, truth, q, truth.measure(q, rng), qh, truth.measure(qh, rng)
