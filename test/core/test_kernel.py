"""The compiled kernel as a package: its cache follows all its sources, its structures name its arrays."""

import os
import shutil
import subprocess
import sys

import numpy as np
import pytest

from microwalk_ros.core import kernel
from microwalk_ros.core.kernel import sources


def test_every_kernel_function_s_compile_cache_is_stamped_with_all_the_kernel_s_sources():
    """numba stamps a cached function with its own file: the step loop would load stale code
    inlined from contact.py after contact.py changed. Each kernel function's locator is the
    package's, whose stamp is the digest of every file its machine code can contain."""
    for function in (kernel.advance, kernel.advance_batch, kernel.voltage, kernel.exact_workspace):
        locator = function._cache._impl.locator
        assert isinstance(locator, sources._PackageStamp), type(locator)
        assert locator.get_source_stamp() == sources.sources_digest()
    names = {p.name for p in sources.SOURCE_FILES}
    assert {"step.py", "contact.py", "free_motion.py", "drive.py", "oscillator.py"} <= names


def test_the_kernel_s_digest_changes_with_any_of_its_files(tmp_path, monkeypatch):
    copy = tmp_path / "kernel"
    shutil.copytree(sources.KERNEL_DIR, copy, ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(sources.KERNEL_DIR.parent / "oscillator.py", tmp_path / "oscillator.py")
    monkeypatch.setattr(sources, "KERNEL_DIR", copy)
    monkeypatch.setattr(sources, "SOURCE_FILES", (*sorted(copy.glob("*.py")), tmp_path / "oscillator.py"))
    before = sources.sources_digest()
    for name in ("contact.py", "../oscillator.py"):
        path = copy / name
        path.write_text(path.read_text() + "\n# edited\n")
        after = sources.sources_digest()
        assert after != before, name
        before = after


def test_a_step_model_shares_the_assembled_arrays(proto_80mm):
    """The kernel's view of a model is the model's arrays by name, not a copy that could go stale."""
    from microwalk_ros.core.robot import RunParams, assemble
    from microwalk_ros.io.config import surface

    model = assemble(proto_80mm.params, RunParams(surface("wood"), time_step_s=20e-6))
    view = model.step_model
    assert view.mode_par is model.mode_par and view.delassus is model.delassus and view.scalars is model.scalars
    np.testing.assert_array_equal(view.jac_t, model.mode_jac.T)
    assert view.jac_t.flags.c_contiguous


_RUN = """
import numpy as np
from microwalk_ros.core.actuation import tripod
from microwalk_ros.core.robot import RunParams
from microwalk_ros.core.simulation import Simulation
from microwalk_ros.io.config import load_robot, surface
sim = Simulation(load_robot("proto_80mm").params, RunParams(surface("wood"), time_step_s=80e-6), tripod(45, 130))
trajectory = sim.step(7500, 25)
print(repr(float(sim.path[3])), repr(float(np.abs(trajectory.feet).sum())))
"""


@pytest.mark.slow
def test_a_run_s_numbers_do_not_depend_on_whether_its_process_compiled_the_kernel(tmp_path):
    """The same run in a process that compiles the kernel from nothing and in one that loads it
    from the cache: identical to the bit (a sweep's workers and its parent must agree). The 130 Hz
    drive at 80 us is chaotic enough that a difference in the last bit shows within 0.6 s."""
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "empty"))
    fresh = subprocess.run([sys.executable, "-c", _RUN], env=env, capture_output=True, text=True, timeout=900)
    assert fresh.returncode == 0, fresh.stderr[-3000:]
    cached = subprocess.run([sys.executable, "-c", _RUN], env=env, capture_output=True, text=True, timeout=900)
    assert cached.returncode == 0, cached.stderr[-3000:]
    assert fresh.stdout == cached.stdout


def test_a_recording_too_large_for_memory_fails_before_it_steps_and_leaves_the_simulation_as_it_was(proto_80mm):
    from microwalk_ros.core.actuation import tripod
    from microwalk_ros.core.robot import RunParams
    from microwalk_ros.core.simulation import Simulation, Trajectory, available_memory_bytes
    from microwalk_ros.io.config import surface

    sim = Simulation(proto_80mm.params, RunParams(surface("wood"), time_step_s=1e-4), tripod(30.0, 120.0))
    sim.step(50)
    before = (sim.t, sim.x.copy(), sim.v.copy(), sim.path.copy())
    free = available_memory_bytes()
    assert free is not None and free > 0  # Linux: MemAvailable
    n = 2 * free // Trajectory.nbytes_for(1, sim.model.n_legs)
    with pytest.raises(ValueError, match=r"GiB of memory is free: shorten the run or lower its sample rate"):
        sim.step(int(n), 1)
    assert sim.t == before[0] and np.array_equal(sim.x, before[1]) and np.array_equal(sim.v, before[2])
    assert np.array_equal(sim.path, before[3])
    assert len(sim.step(100, 10).t) == 10  # and it steps on as before
