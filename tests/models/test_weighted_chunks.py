"""``weighted_jacobian`` on many poses runs in chunks: the same blocks as one pose at a time."""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pytest

import optdesign
from optdesign.io.examples import example_path
from optdesign.io.robot_files import robot_from_dict
from optdesign.models import base


def _tracker_ur5():
    cfg = tomllib.loads(Path(example_path("ur5")).read_text())
    m = cfg.setdefault("measurement", {})
    m.pop("noise_std_m", None)
    m.update(noise_model="tracker", distance_std_m=[1e-5, 3e-7], transverse_std_m=[1.5e-5, 6e-6],
             tracker_position_m=[2.5, 0.3, 0.4])
    return robot_from_dict(cfg)


@pytest.mark.parametrize("which", ["ur5", "irb120", "ur5-tracker"])
def test_chunked_blocks_equal_the_pose_by_pose_ones(which, monkeypatch) -> None:
    model = _tracker_ur5() if which == "ur5-tracker" else optdesign.load_example(which)
    q = model.random_poses(23, np.random.default_rng(2))
    # One pose at a time: each call is below the chunk size (the plain path), and for the
    # tracker R^-1/2 J is formed here from the model's own whitening and Jacobian.
    ref = []
    for qi in q:
        J = model.jacobian(qi[None])
        W = model.whitening(qi[None])
        ref.append(J / model.noise_std[None, :, None] if W is None else W @ J)
    assert (model.whitening(q[:1]) is not None) == (which == "ur5-tracker")
    monkeypatch.setattr(base, "WEIGHTED_CHUNK", 5)            # 5 chunks, the last one short
    B = model.weighted_jacobian(q)
    assert B.shape == (23,) + ref[0].shape[1:]
    np.testing.assert_allclose(B, np.concatenate(ref), rtol=1e-12, atol=0)
