"""Loads the compiled core, with a message that says how to build it when it is missing."""

from __future__ import annotations

import os

# OpenMP threads that spin at barriers burn the cores other processes need, and on a busy machine
# a second thread then makes a solve slower than one (measured in bench/). Sleeping at barriers
# costs microseconds per sweep. A value the user set wins; it must be set before the load.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

try:
    from hjspar import _core as core
except ImportError as err:  # pragma: no cover - exercised only on broken installs
    raise ImportError(
        "hjspar's compiled core (hjspar._core) could not be imported: "
        f"{err}. Build and install it from the source tree with "
        "`pip install torch==2.13.0 && pip install .` (a C++17 compiler and CMake are needed; "
        "OpenMP is used when the compiler has it). For development: "
        "`pip install scikit-build-core pybind11 cmeel-eigen` then "
        "`pip install --no-build-isolation -e .`."
    ) from err

__all__ = ["core"]
