"""What the compiled modules of the kernel share: numba's fast-math flags, their sources, and one cache stamp.

The kernel is one compiled unit spread over several modules (:data:`KERNEL_MODULES`): the entry points of
:mod:`model.physics.kernel` inline the element forces of :mod:`model.physics.forces`, the time terms of
:mod:`model.physics.time_terms` and the Hertz law of :mod:`model.physics.hertz`, and read the indices of
:mod:`model.physics.layout` as constants. Numba's on-disk cache (``cache=True``) notices an edit of the file
that holds a compiled function, not of the files whose functions it inlines or whose constants it reads
(numba's "Cache invalidation" limitation), so an edit of ``forces.py`` alone would leave the machine code of
``kernel.py``'s entry points as it was. :func:`share_cache_stamp` keys the cache of every compiled function
of these modules to all their sources at once: an edit of any of them compiles the whole kernel again, as
when it was one file.
"""

from __future__ import annotations

import hashlib
import sys
from pathlib import Path
from typing import Any


def load_blas_alone() -> bool:
    """Load scipy's BLAS capsules (``scipy.linalg.cython_blas``) on their own, before numba looks for them, unless
    ``scipy.linalg`` is loaded already; whether they were.

    At its first dispatch, even of machine code loaded from its cache, numba checks that a BLAS is there for
    ``np.dot`` (``numba.np.arraymath`` imports ``scipy.linalg.cython_blas``). That import runs the whole
    ``scipy.linalg`` package first: 0.23 s of the 1.2 s `planetscope simulate` takes, for a kernel that calls no
    BLAS. The extension module needs nothing of its package, so it is loaded here as the import system loads it,
    from the same file under the same name, and a later ``import scipy.linalg`` finds it and uses it. Anything
    unexpected leaves the import to numba as before."""
    name = "scipy.linalg.cython_blas"
    if "scipy.linalg" in sys.modules or name in sys.modules:
        return False
    try:
        import importlib.machinery
        import importlib.util

        package = importlib.util.find_spec("scipy.linalg")  # imports scipy, not scipy.linalg
        locations = package.submodule_search_locations if package is not None else None
        spec = importlib.machinery.PathFinder.find_spec(name, locations)
        if spec is None or not isinstance(spec.loader, importlib.machinery.ExtensionFileLoader):
            return False
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        try:
            spec.loader.exec_module(module)
        except BaseException:
            del sys.modules[name]
            raise
    except Exception:  # noqa: BLE001 - any surprise: numba imports it the usual way
        return False
    sys.meta_path.insert(0, _AttachToPackage("scipy.linalg", "cython_blas", module))
    return True


class _AttachToPackage:
    """An import hook until ``package`` is imported: its submodule loaded before it (``name``) is then set as its
    attribute, as the import system does when it loads a submodule after its package. It stays until the package
    has run (a mere ``find_spec`` of it is not its import)."""

    def __init__(self, package: str, name: str, module: Any) -> None:
        self.package, self.name, self.module = package, name, module

    def find_spec(self, fullname: str, path: Any = None, target: Any = None) -> Any:
        if fullname != self.package:
            return None
        import importlib.machinery

        spec = importlib.machinery.PathFinder.find_spec(fullname, path)
        loader = spec.loader if spec is not None else None
        if loader is None or not hasattr(loader, "exec_module"):
            return spec
        run = loader.exec_module
        hook = self

        def exec_module(package_module: Any) -> None:
            run(package_module)
            setattr(package_module, hook.name, hook.module)
            if hook in sys.meta_path:
                sys.meta_path.remove(hook)

        loader.exec_module = exec_module  # type: ignore[method-assign,assignment]
        return spec


load_blas_alone()

from numba.core.dispatcher import Dispatcher  # noqa: E402 - after the BLAS capsules, for numba's check

#: LLVM fast-math flags for the force loop: contraction to FMA and reassociation
#: (results move by ~1e-13 relative); not nnan/ninf, so a NaN stays a NaN.
FASTMATH = {"contract", "reassoc", "arcp", "nsz"}

#: The modules of this package whose code is compiled into the kernel's machine code, this one included.
KERNEL_MODULES = ("compiling", "layout", "hertz", "time_terms", "forces", "kernel")


def kernel_sources() -> tuple[Path, ...]:
    """The source files of :data:`KERNEL_MODULES`: what the kernel's machine code is compiled from."""
    folder = Path(__file__).resolve().parent
    return tuple(folder / f"{name}.py" for name in KERNEL_MODULES)


def _sources_digest() -> bytes:
    h = hashlib.sha256()
    for path in kernel_sources():
        h.update(path.name.encode() + b"\0" + path.read_bytes() + b"\0")
    return h.digest()


#: The freshness stamp of the kernel's cached machine code: a hash of all of :func:`kernel_sources`.
CACHE_STAMP = _sources_digest()


def share_cache_stamp(namespace: dict[str, Any]) -> list[str]:
    """Key numba's cache of the compiled functions defined in a kernel module (its ``globals()``) to
    :data:`CACHE_STAMP` instead of to that module's own source; the names of the functions so keyed.

    Numba compares the stamp it kept beside a function's cached machine code with the one its cache
    holds (``IndexDataCacheFile._source_stamp``, set when the function is decorated, read at its first
    call): a different one recompiles. That attribute is numba's own; were it gone, the cache would
    notice edits of each function's own file only, and ``tests/physics/test_kernel_cache.py`` fails.
    """
    keyed = []
    for name, value in namespace.items():
        if isinstance(value, Dispatcher) and value.py_func.__module__ == namespace["__name__"]:
            index = getattr(getattr(value, "_cache", None), "_cache_file", None)
            if index is not None and hasattr(index, "_source_stamp"):
                index._source_stamp = CACHE_STAMP
                keyed.append(name)
    return keyed
