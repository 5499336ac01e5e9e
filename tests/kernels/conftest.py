"""The C kernels compiled on their own (as the FMU's layer compiles them), for the tests
that run them against the numpy model without an FMU."""
from __future__ import annotations

import ctypes

import pytest

from fmi_facade import kernels
from fmi_facade.native import kernel_library


@pytest.fixture(scope="session")
def kernel_steps(tmp_path_factory):
    """{"plant": step, "controller": step}: the kernels' steps as ctypes functions."""
    lib = ctypes.CDLL(str(kernel_library(tmp_path_factory.mktemp("kernels"))))
    return {name: kernels.step_function(ctypes.cast(getattr(lib, f"cosim_{name}_step"),
                                                    ctypes.c_void_p).value)
            for name in ("plant", "controller")}
