"""The GPU backend through the bindings, the missing-adapter error, and the GIL release."""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

import swarmcover as sc


def gpu_engine(**kwargs):
    try:
        return sc.Engine(backend="gpu", **kwargs)
    except sc.NoAdapterError:
        if os.environ.get("SWARMCOVER_REQUIRE_GPU") == "1":
            raise
        pytest.skip("no GPU adapter (set SWARMCOVER_REQUIRE_GPU=1 to make this a failure)")


def test_gpu_matches_cpu(rng):
    spec = "ring:cx=5,cy=5,r=3,sigma2=0.1,peak=1,floor=0.01"
    pos = np.concatenate([rng.uniform(0, 10, size=(40, 2)), [[5.0, 5.0], [5.0, 5.0]]])
    gpu = gpu_engine(grid=(96, 80), labels="exact")
    assert gpu.backend == "gpu" and gpu.adapter.startswith("gpu: ")
    cpu = sc.Engine(grid=(96, 80), backend="cpu")
    g, c = gpu.integrate(spec, pos), cpu.integrate(spec, pos)
    # Exact labels agree but for ties rounded differently in f32; masses carry the GPU's
    # fixed-point density quantisation.
    assert np.mean(gpu.labels() == cpu.labels()) > 0.999
    np.testing.assert_allclose(g.mass, c.mass, rtol=2e-3, atol=1e-6)
    np.testing.assert_allclose(g.centroid, c.centroid, atol=2e-2)
    assert g.cells.sum() == c.cells.sum() == 96 * 80


def test_gpu_without_adapter_raises_no_adapter_error():
    code = (
        "import swarmcover as sc\n"
        "try:\n"
        "    sc.Engine(backend='gpu')\n"
        "except sc.NoAdapterError as e:\n"
        "    assert isinstance(e, RuntimeError)\n"
        "    print('NoAdapterError:', e)\n"
        "else:\n"
        "    print('opened')\n"
    )
    env = {**os.environ, "WGPU_ADAPTER_NAME": "no-such-adapter-xyz"}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.startswith("NoAdapterError: no GPU adapter found"), out.stdout
    assert "no-such-adapter-xyz" in out.stdout and "--backend cpu" in out.stdout
    # auto falls back to the CPU in the same situation
    code_auto = "import swarmcover as sc; print(sc.Engine(backend='auto').backend)"
    out = subprocess.run([sys.executable, "-c", code_auto], capture_output=True, text=True, env=env, timeout=120)
    assert out.stdout.strip() == "cpu", out.stderr


def progress_during(call) -> tuple[int, float]:
    """How far a pure-Python counting thread gets while `call()` runs in this thread."""
    count = [0]
    stop = threading.Event()

    def spin():
        while not stop.is_set():
            count[0] += 1

    t = threading.Thread(target=spin)
    t.start()
    time.sleep(0.05)
    c0, t0 = count[0], time.perf_counter()
    call()
    c1, t1 = count[0], time.perf_counter()
    stop.set()
    t.join()
    return c1 - c0, t1 - t0


def test_integrate_releases_the_gil():
    # The paper's moving ring is resampled every call: a long native call per integrate.
    eng = sc.Engine(grid=(1024, 1024), backend="cpu")
    d = sc.Density("ring:cx=5,cy=5,r0=0.5,r1=4,t0=0,T=10,sigma2=0.05,peak=1,floor=0.001")
    pos = np.random.default_rng(0).uniform(0, 10, size=(3000, 2))

    def work():
        for k in range(4):
            eng.integrate(d, pos, t=0.5 + k)

    ticks, seconds = progress_during(work)
    assert seconds > 0.05
    # Holding the GIL, the counting thread would not run at all during the native calls
    # (CPython switches threads only between bytecodes).
    assert ticks > 10_000 * seconds, (ticks, seconds)


def test_batch_step_and_simulation_release_the_gil():
    v = sc.envs.CoverageVecEnv(32, 16, grid=128, seed=0)
    v.reset(seed=0)
    actions = np.zeros((32, 16, 2))

    def steps():
        for _ in range(20):
            v.step(actions)

    ticks, seconds = progress_during(steps)
    assert ticks > 5_000 * seconds, (ticks, seconds)
    sim = sc.Simulation("paper", duration=4.0, backend="cpu")
    ticks, seconds = progress_during(lambda: sim.run())
    assert ticks > 5_000 * seconds, (ticks, seconds)


def test_gpu_batch_equals_cpu_batch(rng):
    """A CoverageBatch on the GPU (one BatchEngine: one device, one submit a step) steps like
    the CPU batch: identical poses, centroids within the GPU's fixed-point tolerance."""
    kw = dict(num_envs=5, num_agents=6, grid=(48, 40), seed=3)
    try:
        gpu = sc.CoverageBatch(backend="gpu", **kw)
    except sc.NoAdapterError:
        if os.environ.get("SWARMCOVER_REQUIRE_GPU") == "1":
            raise
        pytest.skip("no GPU adapter (set SWARMCOVER_REQUIRE_GPU=1 to make this a failure)")
    cpu = sc.CoverageBatch(backend="cpu", **kw)
    assert gpu.adapter.startswith("gpu: ") and cpu.adapter.startswith("cpu")
    for step in range(6):
        actions = rng.uniform(-1, 1, size=(5, 6, 2))
        mask = np.array([step == 3, False, False, step == 4, False])
        _, rg, _, _, ig = gpu.step(actions, mask)
        _, rc, _, _, ic = cpu.step(actions, mask)
        np.testing.assert_array_equal(ig[0], ic[0])  # positions
        np.testing.assert_allclose(ig[1], ic[1], atol=2e-3)  # centroids (m)
        np.testing.assert_allclose(ig[2], ic[2], rtol=2e-3)  # coverage cost
        np.testing.assert_allclose(rg, rc, atol=2e-3)
        assert rg[mask].tolist() == [0.0] * int(mask.sum())
