"""Sensing: delays, low-pass and estimation noise do what they say."""

from __future__ import annotations

import numpy as np
import pytest

from wbc.plant import EstimationNoise, Sample, SensingParameters, Sensors
from wbc.plant.sensing import whole_steps

STEP = 0.001
NQ, NV = 9, 8  # a free flyer and two joints
Q_INDEX, V_INDEX = [7, 8], [6, 7]


def sample(k: int) -> Sample:
    """A plant whose every coordinate and wrench component equals the step index ``k``."""
    q = np.full(NQ, float(k))
    q[3:7] = (0.0, 0.0, 0.0, 1.0)
    return Sample(q, np.full(NV, float(k)), {"left": np.full(6, float(k))})


def run(parameters: SensingParameters, steps: int, read_every: int = 10) -> list[Sample]:
    sensors = Sensors(parameters, STEP, Q_INDEX, V_INDEX)
    sensors.reset(sample(0))
    reads = []
    for k in range(steps):
        if k % read_every == 0:
            reads.append(sensors.read(sample(k)))
        else:
            sensors.record(sample(k))
    return reads


def test_defaults_read_the_control_steps_state() -> None:
    assert not Sensors(SensingParameters(), STEP, Q_INDEX, V_INDEX).every_step
    for k, read in zip(range(0, 100, 10), run(SensingParameters(), 100), strict=True):
        assert read.q[7] == k and read.v[6] == k and read.wrenches["left"][2] == k


def test_latency_and_ft_delay_add_up_on_the_wrenches() -> None:
    reads = run(SensingParameters(latency=0.003, ft_delay=0.012), 200)
    for k, read in zip(range(0, 200, 10), reads, strict=True):
        assert read.q[7] == max(k - 3, 0)
        assert read.v[7] == max(k - 3, 0)
        assert read.wrenches["left"][0] == max(k - 15, 0)


def test_low_pass_is_the_continuous_step_response() -> None:
    cutoff = 15.0
    sensors = Sensors(SensingParameters(ft_cutoff=cutoff), STEP, Q_INDEX, V_INDEX)
    sensors.reset(Sample(sample(0).q, sample(0).v, {"left": np.zeros(6)}))
    step = Sample(sample(0).q, sample(0).v, {"left": np.ones(6)})
    outputs = [sensors.read(step).wrenches["left"][3] for _ in range(100)]
    t = STEP * np.arange(1, 101)
    np.testing.assert_allclose(outputs, 1 - np.exp(-2 * np.pi * cutoff * t), rtol=1e-12)


NOISE = EstimationNoise(
    base_position=0.01,
    base_orientation=0.02,
    base_linear_velocity=0.03,
    base_angular_velocity=0.04,
    joint_position=0.05,
    joint_velocity=0.06,
)


def noisy_reads(seed: int, count: int = 2000) -> list[Sample]:
    sensors = Sensors(SensingParameters(noise=NOISE, seed=seed), STEP, Q_INDEX, V_INDEX)
    sensors.reset(sample(0))
    return [sensors.read(sample(0)) for _ in range(count)]


def test_estimation_noise_is_seeded_and_of_its_size() -> None:
    first, again, other = noisy_reads(3), noisy_reads(3), noisy_reads(4)
    stack = np.array([np.concatenate([r.q, r.v]) for r in first])
    np.testing.assert_array_equal(stack, [np.concatenate([r.q, r.v]) for r in again])
    assert not np.array_equal(stack, [np.concatenate([r.q, r.v]) for r in other])
    q, v = stack[:, :NQ], stack[:, NQ:]
    expected = {
        "base position": (q[:, :3], NOISE.base_position),
        "joint position": (q[:, 7:], NOISE.joint_position),
        "base linear velocity": (v[:, :3], NOISE.base_linear_velocity),
        "base angular velocity": (v[:, 3:6], NOISE.base_angular_velocity),
        "joint velocity": (v[:, 6:], NOISE.joint_velocity),
    }
    for name, (values, std) in expected.items():
        assert np.std(values) == pytest.approx(std, rel=0.05), name
    # the orientation is a unit quaternion rotated by about base_orientation rad per axis
    quats = q[:, 3:7]
    np.testing.assert_allclose(np.linalg.norm(quats, axis=1), 1.0, atol=1e-12)
    angles = 2 * np.arccos(np.clip(np.abs(quats[:, 3]), 0, 1))
    assert np.sqrt(np.mean(angles**2) / 3) == pytest.approx(NOISE.base_orientation, rel=0.05)
    assert all(np.array_equal(r.wrenches["left"], sample(0).wrenches["left"]) for r in first)


def test_delays_must_be_whole_steps() -> None:
    assert whole_steps(0.003, STEP) == 3
    with pytest.raises(ValueError, match="whole number"):
        Sensors(SensingParameters(latency=0.0015), STEP, Q_INDEX, V_INDEX)
    with pytest.raises(ValueError):
        SensingParameters(ft_cutoff=0.0)
    with pytest.raises(ValueError):
        EstimationNoise(joint_position=-1.0)
