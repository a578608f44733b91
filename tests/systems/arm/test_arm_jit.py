"""The compiled kernels' numba cache is dropped when a kernel's source changes."""

from powerassist.systems.arm import arm_jit


def test_stale_numba_cache_is_dropped_when_the_sources_change(tmp_path):
    mod = tmp_path / "user_batch.py"
    mod.write_text("# a module with cached numba functions that call the kernels\n")
    extra = tmp_path / "extra_kernel.py"
    extra.write_text("x = 1\n")
    cache = tmp_path / "__pycache__"
    cache.mkdir()
    files = [cache / "user_batch.f-3.py311.nbi", cache / "user_batch.f-3.py311.1.nbc"]
    for f in files:
        f.write_text("compiled")
    arm_jit.drop_stale_cache([mod], [extra])  # no stamp yet: dropped, stamp written
    assert not any(f.exists() for f in files)
    assert (cache / "user_batch.kernels.sha256").exists()
    for f in files:
        f.write_text("compiled")
    arm_jit.drop_stale_cache([mod], [extra])  # same sources: kept
    assert all(f.exists() for f in files)
    extra.write_text("x = 2\n")  # a kernel source changed: dropped
    arm_jit.drop_stale_cache([mod], [extra])
    assert not any(f.exists() for f in files)
