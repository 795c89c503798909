"""The compiled kernels' cache folder is named by their sources, so an edit rebuilds them."""

from __future__ import annotations

import os

from teachingbot_cli import jit_cache


def test_numba_caches_under_the_digest_of_the_kernel_sources():
    from numba.core import config

    digest = jit_cache.sources_digest()
    if os.environ.get("NUMBA_CACHE_DIR", "").endswith(digest):  # not chosen by the user
        assert config.CACHE_DIR.endswith(digest)


def test_the_digest_covers_every_kernel_file(tmp_path, monkeypatch):
    import shutil

    for rel in jit_cache.KERNEL_SOURCES:
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(jit_cache.PACKAGE_DIR / rel, tmp_path / rel)
    monkeypatch.setattr(jit_cache, "PACKAGE_DIR", tmp_path)
    before = jit_cache.sources_digest()
    for rel in jit_cache.KERNEL_SOURCES:
        with open(tmp_path / rel, "a", encoding="utf-8") as f:
            f.write("\n# edited\n")
        after = jit_cache.sources_digest()
        assert after != before, rel
        before = after


def test_a_folder_chosen_by_the_user_is_kept(monkeypatch):
    monkeypatch.setenv("NUMBA_CACHE_DIR", "/somewhere/else")
    jit_cache.configure()
    assert os.environ["NUMBA_CACHE_DIR"] == "/somewhere/else"


def test_every_file_with_a_compiled_kernel_is_in_the_digest():
    with_kernels = {p.relative_to(jit_cache.PACKAGE_DIR).as_posix()
                    for p in jit_cache.PACKAGE_DIR.rglob("*.py")
                    if "@njit" in p.read_text(encoding="utf-8")}
    assert with_kernels <= set(jit_cache.KERNEL_SOURCES)


def test_numpy_only_turns_the_optional_kernels_off_and_back_on():
    import numba

    if numba.config.DISABLE_JIT:
        import pytest

        pytest.skip("numba's JIT is disabled (NUMBA_DISABLE_JIT): no kernels to turn off")
    name = "teachingbot_cli.characters.icp_kernel"
    assert jit_cache.optional_kernels(name) is not None  # numba is loaded in the suite
    with jit_cache.numpy_only():
        assert jit_cache.optional_kernels(name) is None
        with jit_cache.numpy_only():
            assert jit_cache.optional_kernels(name) is None
        assert jit_cache.optional_kernels(name) is None  # the outer one still holds
    assert jit_cache.optional_kernels(name) is not None
    try:
        with jit_cache.numpy_only():
            raise RuntimeError
    except RuntimeError:
        pass
    assert jit_cache.optional_kernels(name) is not None
