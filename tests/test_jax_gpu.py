"""thelen.jax on a GPU: the same code, no changes; runs only where JAX sees a GPU.

The results on the GPU equal those on the CPU: evaluate to 1e-12 of the natural
scales (XLA's GPU transcendental functions differ from the CPU's by ulps), and a
short vmapped simulation to 1e-7 of the peak force.
"""

from __future__ import annotations

import numpy as np
import pytest

from jax_support import float64, jax, jnp  # noqa: F401 (float64: autouse)

import thelen
import thelen.jax as tj
from states import random_params, random_states, scales


def _gpus():
    try:
        return jax.devices("gpu")
    except RuntimeError:
        return []


pytestmark = [pytest.mark.gpu, pytest.mark.skipif(not _gpus(), reason="JAX sees no GPU here (the GPU test runs on a machine with one)")]


def test_evaluate_on_gpu_equals_cpu():
    rng = np.random.default_rng(3)
    params = random_params(rng, 5000)
    a, lm, lmt, u, vmt = random_states(rng, params)
    pj = tj.as_jax(params)
    f = jax.jit(tj.opensim2.evaluate)
    cpu = f(*jax.device_put((pj, a, lm, lmt, u, vmt), jax.devices("cpu")[0]))
    gpu = f(*jax.device_put((pj, a, lm, lmt, u, vmt), _gpus()[0]))
    assert list(gpu["tendon_force"].devices())[0].platform == "gpu"
    sc = scales(params, {})
    for k in ("tendon_force", "active_fiber_force", "passive_fiber_force", "pennation_angle", "tendon_length"):
        c, g = np.asarray(cpu[k]), np.asarray(gpu[k])
        assert np.all(np.abs(c - g) <= 1e-12 * np.maximum(np.abs(c), sc[k])), k


def test_simulate_on_gpu_equals_cpu():
    p = thelen.MuscleParams.stack([thelen.MuscleParams(optimal_fiber_length=0.05 + 0.001 * i, tendon_slack_length=0.25) for i in range(8)])
    t = np.linspace(0.0, 0.2, 41)
    exc = thelen.Signal.steps([0.0, 0.05, 0.1, 0.2], [0.1, 0.1, 0.9, 0.3])
    mtu = thelen.Signal.cubic(np.linspace(0, 0.2, 11), 0.3 + 0.005 * np.sin(np.linspace(0, 3, 11)))
    with jax.default_device(jax.devices("cpu")[0]):
        cpu = tj.simulate(p, t, exc, mtu, rtol=1e-9)
    with jax.default_device(_gpus()[0]):
        gpu = tj.simulate(p, t, exc, mtu, rtol=1e-9)
    assert gpu.success and list(gpu.tendon_force.devices())[0].platform == "gpu"
    assert np.max(np.abs(np.asarray(gpu.tendon_force) - np.asarray(cpu.tendon_force))) < 1e-7 * np.max(np.asarray(cpu.tendon_force))
