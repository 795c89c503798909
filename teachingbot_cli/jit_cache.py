"""Where numba caches the compiled 1 kHz kernels: a folder named by a digest of their sources.

numba's own cache checks only the file that defines a kernel, but the kernels here call kernels
of other files (the simulation's fused step calls ``control.controller.tick``, which calls
``control.safety`` and reads the state layout of ``robot.interface``). An edit to one of those
would leave a stale build in use. Naming the cache folder by a digest of every kernel source
makes any edit start a fresh build. A ``NUMBA_CACHE_DIR`` set by the user is left alone.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import sys
from collections.abc import Iterator
from pathlib import Path

from teachingbot_cli.paths import cache_dir

PACKAGE_DIR = Path(__file__).resolve().parent

KERNEL_SOURCES = ("control/controller.py", "control/safety.py", "robot/interface.py",
                  "robot/mujoco_sim.py", "robot/fr3.py", "style/em.py", "learner/hand.py",
                  "characters/icp_kernel.py", "characters/graph_kernel.py",
                  "characters/stroke_kernel.py")
"""Every file that defines a compiled kernel or a layout one compiles in."""


def sources_digest() -> str:
    h = hashlib.sha256()
    for rel in KERNEL_SOURCES:
        h.update(rel.encode())
        h.update((PACKAGE_DIR / rel).read_bytes())
    return h.hexdigest()[:16]


def configure() -> None:
    """Point numba's cache at ``<cache>/numba/<digest>`` unless the user chose a folder."""
    if os.environ.get("NUMBA_CACHE_DIR"):
        return
    folder = str(cache_dir() / "numba" / sources_digest())
    os.environ["NUMBA_CACHE_DIR"] = folder
    config = sys.modules.get("numba.core.config")
    if config is not None:  # numba was imported first: it has read its settings already
        config.CACHE_DIR = folder


_NUMPY_ONLY = [False]


@contextlib.contextmanager
def numpy_only() -> Iterator[None]:
    """Within it the optional kernels are not used even where numba is loaded: the character
    code runs its plain numpy functions, as a process without numba (``tb characters
    extract``) does — for measuring and comparing the two paths in one process."""
    before = _NUMPY_ONLY[0]
    _NUMPY_ONLY[0] = True
    try:
        yield
    finally:
        _NUMPY_ONLY[0] = before


def numba_loaded() -> bool:
    """Whether numba is imported already and compiling (not ``NUMBA_DISABLE_JIT``). The
    character code's optional kernels are used only then: the study's process loads numba for
    its 1 kHz kernels anyway, a single ``tb characters extract`` would pay more for importing it
    than the compiled loops save on one photo."""
    numba = sys.modules.get("numba")
    return numba is not None and not numba.config.DISABLE_JIT


def optional_kernels(module: str):  # noqa: ANN201 - a module
    """The kernel module ``module`` (imported, so compiled or loaded from the cache) where
    numba is loaded already (:func:`numba_loaded`), else None: the caller runs its plain
    numpy functions (also inside :func:`numpy_only`)."""
    if _NUMPY_ONLY[0] or not numba_loaded():
        return None
    import importlib

    return importlib.import_module(module)
