"""An unknown value reference is named as the host passed it: fmi2ValueReference is an
unsigned 32-bit integer, and 2^32 - 1 was printed as -1 (pythonfmu 0.7 hands the slave a
signed int)."""
from __future__ import annotations

import pytest
from fmpy.fmi2 import fmi2Real, fmi2ValueReference

from cosim.engine.fmu_instance import FmuCallError, FmuInstance


@pytest.mark.parametrize("vr", [2**32 - 1, 2**31])
def test_an_unknown_value_reference_is_printed_unsigned(plant_fmu_path, vr):
    with FmuInstance(plant_fmu_path, "plant") as fmu:
        fmu.setup(0.0)
        fmu.enter_initialization()
        fmu.exit_initialization()
        vrs, values = (fmi2ValueReference * 1)(vr), (fmi2Real * 1)()
        with pytest.raises(FmuCallError) as err:
            fmu.call("fmi2GetReal", fmu.fmu.fmi2GetReal, fmu.fmu.component, vrs, 1, values)
        assert f"value reference {vr}" in str(err.value), str(err.value)
