"""Positions -> speed: each pure step on crafted inputs, and the pelvis estimate on real clips."""

from __future__ import annotations

import numpy as np
import pytest
from mocap_stream.errors import FeatureError
from mocap_stream.method import speed as sp
from mocap_stream.method.bvh import read_bvh
from mocap_stream.method.features import clip_point
from mocap_stream.method.kinematics import forward_kinematics
from mocap_stream.method.skeleton import PELVIS, ROLES, map_roles
from scipy.ndimage import gaussian_filter1d

from conftest import require_shared, shared_clips


def _standing(n_frames: int = 1) -> np.ndarray:
    """A figure 1.7 units high: pelvis at 1, knees 0.5, ankles 0.05, neck 1.5, head 1.7."""
    pose = {
        "pelvis": (0, 1, 0), "hip_l": (0.1, 0.95, 0), "hip_r": (-0.1, 0.95, 0),
        "knee_l": (0.1, 0.5, 0), "knee_r": (-0.1, 0.5, 0), "ankle_l": (0.1, 0.05, 0),
        "ankle_r": (-0.1, 0.05, 0), "toe_l": (0.1, 0, 0.1), "toe_r": (-0.1, 0, 0.1),
        "neck": (0, 1.5, 0), "head": (0, 1.7, 0), "shoulder_l": (0.2, 1.45, 0),
        "shoulder_r": (-0.2, 1.45, 0), "elbow_l": (0.45, 1.45, 0), "elbow_r": (-0.45, 1.45, 0),
        "wrist_l": (0.7, 1.45, 0), "wrist_r": (-0.7, 1.45, 0), "finger_l": (0.8, 1.45, 0),
        "finger_r": (-0.8, 1.45, 0),
    }  # fmt: skip
    one = np.array([pose[role] for role in ROLES], dtype=float)
    return np.repeat(one[None], n_frames, axis=0)


def test_body_height_sums_leg_trunk_and_head() -> None:
    positions = _standing(3)
    leg = np.hypot(0.1, 0.5) + 0.45  # |knee - pelvis| + |ankle - knee|
    assert sp.body_height(positions) == pytest.approx(leg + 0.5 + 0.2)
    assert sp.body_height(positions * 100) == pytest.approx(100 * (leg + 0.7))


def _rotation_z(angle: np.ndarray) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    r = np.zeros((angle.size, 3, 3))
    r[:, 0, 0], r[:, 0, 1], r[:, 1, 0], r[:, 1, 1], r[:, 2, 2] = c, -s, s, c, 1
    return r


def test_a_rigidly_moving_body_has_zero_pelvis_frame_speed() -> None:
    n = 50
    rotation = _rotation_z(np.linspace(0, 3, n))
    shift = np.stack([np.linspace(0, 5, n), np.zeros(n), np.zeros(n)], axis=1)
    world = np.einsum("fij,fkj->fki", rotation, _standing(n)) + shift[:, None]
    height = sp.body_height(world)
    local = sp.normalise(world, rotation, height)
    np.testing.assert_allclose(local, local[:1].repeat(n, axis=0), atol=1e-12)
    np.testing.assert_allclose(local[0, PELVIS], 0, atol=1e-15)
    assert np.max(sp.speed(local, 0.01)) < 1e-9
    # the estimate from hips and neck sees the same rigid motion
    estimated = sp.estimate_pelvis_rotation(world)
    assert np.max(sp.speed(sp.normalise(world, estimated, height), 0.01)) < 1e-9


def test_speed_uses_only_the_principal_joints_and_divides_by_dt() -> None:
    positions = _standing(2)
    positions[1, PELVIS] += 10.0  # pelvis and hips are not among the 16
    positions[1, ROLES.index("head")] += [0.3, 0.4, 0]  # moves 0.5
    np.testing.assert_allclose(sp.speed(positions, 0.1), [5.0])


def test_lead_in_drops_reference_pose_frames() -> None:
    rng = np.random.default_rng(0)
    walk = np.cumsum(rng.normal(scale=0.01, size=(40, len(ROLES), 3)), axis=0)
    t_pose = walk[:1] + 1.0  # a far-away first frame: a jump of ~100 x the median step
    assert sp.lead_in_frames(walk, 0.01) == 0
    assert sp.lead_in_frames(np.concatenate([t_pose, walk]), 0.01) == 1
    assert sp.lead_in_frames(np.concatenate([t_pose, t_pose + 2, walk]), 0.01) == 2
    jumps = np.concatenate([t_pose + 3 * k for k in range(8)] + [walk])
    assert sp.lead_in_frames(jumps, 0.01) == 5  # capped


@pytest.mark.parametrize(("ratio", "dropped"), [(4.9, 0), (5.0, 0), (5.1, 1)])
def test_lead_in_threshold_is_strictly_five_times_the_median(ratio: float, dropped: int) -> None:
    # Steps of 0.25 (exact in binary, so 5.0 x sits exactly on the threshold) by one joint along
    # x, the first step `ratio` x as long.
    steps = np.full(40, 0.25)
    steps[0] = ratio * 0.25
    positions = np.zeros((41, len(ROLES), 3))
    positions[1:, ROLES.index("head"), 0] = np.cumsum(steps)
    assert sp.lead_in_frames(positions, 1.0) == dropped


def test_trim_bounds_on_crafted_speed() -> None:
    v = np.array([0.0, 0.0, 1.0, 2.0, 3.0, 0.0, 0.0])  # mean 6/7, threshold 0.643
    assert sp.trim_bounds(v) == (2, 4)
    assert sp.trim_bounds(np.array([1.0, 0.7, 0.8, 1.2])) == (0, 3)  # threshold 0.694
    assert sp.trim_bounds(np.array([1.0, 0.7, 0.8, 1.2]), ratio=1.1) == (3, 3)
    with pytest.raises(FeatureError, match="the motion is still"):
        sp.trim_bounds(np.zeros(5))


def test_resample_reproduces_a_cubic_exactly() -> None:
    times = np.cumsum(np.r_[0.0, np.random.default_rng(1).uniform(0.01, 0.03, 99)])
    positions = np.stack([times**3, times**2, times], axis=1)[:, None].repeat(2, axis=1)
    out = sp.resample(positions, times, 50.0)
    grid = times[0] + np.arange(out.shape[0]) / 50.0
    assert grid[-1] <= times[-1] < grid[-1] + 1 / 50
    np.testing.assert_allclose(out[:, 0], np.stack([grid**3, grid**2, grid], axis=1), atol=1e-9)


def test_resample_rejects_unordered_times() -> None:
    with pytest.raises(FeatureError, match="timestamps must increase strictly"):
        sp.resample(np.zeros((3, 1, 3)), np.array([0.0, 0.2, 0.1]), 10.0)
    with pytest.raises(ValueError, match="rate_hz=0.0 must be a finite rate in Hz > 0"):
        sp.resample(np.zeros((3, 1, 3)), np.array([0.0, 0.1, 0.2]), 0.0)


def test_smooth_is_the_pinned_gaussian() -> None:
    x = np.zeros((101, 1, 3))
    x[50] = 1.0
    out = sp.smooth(x, 0.01, sigma_s=0.025)  # sigma = 2.5 samples
    assert out[:, 0, 0].sum() == pytest.approx(1.0)
    lag = np.arange(101) - 50
    kernel = np.where(np.abs(lag) <= 10, np.exp(-0.5 * (lag / 2.5) ** 2), 0.0)  # radius 4 sigma
    np.testing.assert_allclose(out[:, 0, 0], kernel / kernel.sum(), atol=1e-12)
    assert np.all(out[np.abs(np.arange(101) - 50) > 10] == 0)  # truncate = 4 sigma
    assert sp.smooth(x, 0.01, sigma_s=0) is x
    with pytest.raises(ValueError, match="sigma_s=-1.0 must be a finite number of seconds >= 0"):
        sp.smooth(x, 0.01, sigma_s=-1.0)


def test_smooth_repeats_the_edge_samples() -> None:
    # mode="nearest" (METHOD.md): beyond either end the signal holds its first or last value.
    # Checked against a direct weighted sum over clipped indices, near the edges above all.
    x = np.random.default_rng(3).normal(size=(30, 2, 3))
    out = sp.smooth(x, 0.01, sigma_s=0.025)  # sigma = 2.5 samples, radius 10
    lag = np.arange(-10, 11)
    weights = np.exp(-0.5 * (lag / 2.5) ** 2)
    weights /= weights.sum()
    taken = np.clip(np.arange(30)[:, None] + lag, 0, 29)  # (30, 21) sample indices
    expected = np.einsum("k,nkjc->njc", weights, x[taken])
    np.testing.assert_allclose(out, expected, rtol=0, atol=1e-12)


def test_smooth_is_scipys_gaussian_filter_bit_for_bit_on_real_clips() -> None:
    # smooth() correlates with gaussian_filter1d's own taps, made once: the same sums exactly
    require_shared()
    for path in shared_clips()[::20]:
        bvh = read_bvh(path)
        x = forward_kinematics(bvh)[0][:, :16]
        for sigma_s in (0.025, 0.1):
            sigma = sigma_s / bvh.frame_time_s
            expected = gaussian_filter1d(x, sigma, axis=-3, mode="nearest", truncate=4.0)
            assert np.array_equal(sp.smooth(x, bvh.frame_time_s, sigma_s=sigma_s), expected)
            assert (
                sp.gaussian_taps(sigma).size
                == 2 * sp.smooth_radius(bvh.frame_time_s, sigma_s=sigma_s) + 1
            )


def test_estimate_needs_separate_hips() -> None:
    positions = _standing(2)
    positions[:, ROLES.index("hip_r")] = positions[:, ROLES.index("hip_l")]
    with pytest.raises(FeatureError, match="hips coincide"):
        sp.estimate_pelvis_rotation(positions)


@pytest.mark.slow
def test_estimated_pelvis_rotation_against_bvh_rotation_on_real_clips() -> None:
    # Measured on the 146 shared clips (docs/method-notes.md): after the constant rest-pose
    # offset, the estimate follows the BVH pelvis within a median 1.6 deg; the points move by a
    # median 0.055 in q_I and 0.051 in q_C. Asserted with a margin on a spread of layouts.
    require_shared()
    clips = shared_clips()
    chosen = [c for c in clips if c.stem.endswith(("_01", "normal_001", "A_test"))]
    deviation, shift_q_i, shift_q_c = [], [], []
    for path in chosen:
        bvh = read_bvh(path)
        roles = map_roles(bvh.joint_names)
        world, rotations = forward_kinematics(bvh, rotations_of=[roles.indices[PELVIS]])
        positions, truth = world[:, roles.indices], rotations[:, 0]
        estimate = sp.estimate_pelvis_rotation(positions)
        offset = np.einsum("fji,fjk->fik", truth, estimate)  # truth^T estimate, ~constant
        u, _, vt = np.linalg.svd(offset.mean(axis=0))
        relative = np.einsum("ji,fjk->fik", u @ vt, offset)
        cosine = (np.trace(relative, axis1=1, axis2=2) - 1) / 2
        deviation.append(np.degrees(np.median(np.arccos(np.clip(cosine, -1, 1)))))
        exact = clip_point(positions, dt_s=bvh.frame_time_s, pelvis_rotation=truth)
        approx = clip_point(positions, dt_s=bvh.frame_time_s)
        shift_q_i.append(abs(approx.q_I - exact.q_I))
        shift_q_c.append(abs(approx.q_C - exact.q_C))
    assert len({read_bvh(p).joint_names[0] for p in chosen}) >= 4  # several layouts
    assert np.median(deviation) < 5.0
    assert np.median(shift_q_i) < 0.15
    assert np.median(shift_q_c) < 0.15


def test_smooth_refuses_an_absurdly_wide_kernel() -> None:
    with pytest.raises(
        FeatureError, match=r"sigma_s=1.0 at 10000 Hz is 10000 samples; at most 500"
    ):
        sp.smooth(np.zeros((10, 1, 3)), 1e-4, sigma_s=1.0)
