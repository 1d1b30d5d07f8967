"""What the compiled modules of the kernel share: numba's fast-math flags, and the list of their sources.

The kernel is one compiled unit spread over several modules (:data:`KERNEL_MODULES`): the entry points of
:mod:`model.physics.kernel` inline the element forces of :mod:`model.physics.forces`, the time terms of
:mod:`model.physics.time_terms` and the Hertz law of :mod:`model.physics.hertz`, and read the indices of
:mod:`model.physics.layout` as constants.
"""

from __future__ import annotations

from pathlib import Path

#: LLVM fast-math flags for the force loop: contraction to FMA and reassociation
#: (results move by ~1e-13 relative); not nnan/ninf, so a NaN stays a NaN.
FASTMATH = {"contract", "reassoc", "arcp", "nsz"}

#: The modules of this package whose code is compiled into the kernel's machine code, this one included.
KERNEL_MODULES = ("compiling", "layout", "hertz", "time_terms", "forces", "kernel")


def kernel_sources() -> tuple[Path, ...]:
    """The source files of :data:`KERNEL_MODULES`: what the kernel's machine code is compiled from."""
    folder = Path(__file__).resolve().parent
    return tuple(folder / f"{name}.py" for name in KERNEL_MODULES)
