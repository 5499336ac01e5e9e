"""``cosim validate``: fmpy's validation of FMU files and the stepping path of ours."""
from __future__ import annotations

import zipfile
from pathlib import Path


def cmd_validate(args) -> int:
    from fmpy import read_model_description
    from fmpy.validation import validate_fmu

    from fmi_facade.build import stepping_path
    problems = 0
    for fmu in args.fmus:
        if not Path(fmu).is_file():
            raise FileNotFoundError(f"{fmu}: no such FMU")
        if not zipfile.is_zipfile(fmu):
            raise ValueError(f"{fmu}: not an FMU (an FMU is a zip archive; build ours with "
                             f"'cosim build')")
        found = validate_fmu(str(fmu))
        for p in found:
            print(f"{fmu}: {p}")
        if not found:
            print(f"{fmu}: no problems")
        identifier = read_model_description(str(fmu)).coSimulation.modelIdentifier
        if identifier.startswith(("ReservoirPlant", "SuperTwistingController")):
            print(f"{fmu}: stepping: {stepping_path(Path(fmu))}")
        else:
            print(f"{fmu}: stepping: Python (this model has no C kernel)")
        if identifier.startswith("SuperTwistingController"):
            print(f"{fmu}: (a law with rate limits on demand rows that share wells steps in "
                  f"Python: scipy's bounded least squares)")
        problems += len(found)
    return min(problems, 255)


def add_to(sub) -> None:
    v = sub.add_parser("validate", help="fmpy validation; exit code = number of problems")
    v.add_argument("fmus", nargs="+", help="FMU files")
    v.set_defaults(func=cmd_validate)
