"""The C kernels compiled on their own (as the FMU's layer compiles them), for the tests
that run them against the numpy model without an FMU."""
from __future__ import annotations

import pytest

from fmi_facade.native import kernel_steps as compiled_steps


@pytest.fixture(scope="session")
def kernel_steps(tmp_path_factory):
    """{"plant": step, "controller": step}: the kernels' steps as ctypes functions."""
    return compiled_steps(tmp_path_factory.mktemp("kernels"))
