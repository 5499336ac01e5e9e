"""``cosim ssp``: a scenario's closed loop as an SSP 1.0 package and its start values as
an SSV file."""
from __future__ import annotations

from pathlib import Path

from .common import checked, fmu_options, fmus_ready, load, scenario_options


def cmd_ssp(args) -> int:
    from ..engine.ssp import start_values, write_ssp
    if not args.out and not args.ssv:
        raise ValueError("cosim ssp: give --out FILE.ssp, --ssv FILE.ssv or both")
    if args.ssv and Path(args.ssv).suffix != ".ssv":
        raise ValueError(f"--ssv {args.ssv}: expected a file name ending in .ssv")
    scenario = load(args)
    if scenario.kind != "closed-loop":
        raise ValueError(f"{scenario.name}: only closed-loop scenarios make an SSP")
    checked(scenario)
    fmus_ready(args, None, scenario.geometry)  # the plant and controller for it
    if args.ssv:  # first: it takes a moment, the SSP a spin-up
        from ..scenarios.start_values import write_ssv
        values = start_values(scenario, args.fmus, build=False)
        write_ssv(args.ssv, values, name=scenario.name)
        print(f"{args.ssv}: {scenario.name}, the start values of "
              f"{sum(map(len, values.values()))} parameters (cosim run --start-values "
              f"{args.ssv})")
    if not args.out:
        return 0
    fmus_ready(args, ("ScenarioSignals",))  # which knows no geometry
    exp = write_ssp(scenario, Path(args.out), args.fmus, build=False)
    print(f"{args.out}: {scenario.name}, {exp['steps']} steps of {exp['step']:g} s")
    print(f"  run it: {ecos_command()}simulate --path {args.out} --stopTime "
          f"{exp['stop']!r} --stepSize {exp['step']!r} --parameterSet initialValues")
    return 0


def ecos_command() -> str:
    """How to start ecos here: ``ecos`` on PATH, else the binary inside the ecospy wheel,
    which installs none on PATH and ships it without its executable bit."""
    import os
    import shutil
    if shutil.which("ecos"):
        return "ecos "
    try:
        import ecospy
    except ImportError:
        return "ecos "  # not installed here: pip install ecospy (needs Debian's libtbb12)
    except OSError:  # installed, but its library does not load (libtbb.so.12 missing)
        return "ecos (pip install ecospy; it needs libtbb12: apt install libtbb12) "
    binary = Path(ecospy.__file__).parent / "binaries" / "ecos"
    if not binary.is_file():
        return "ecos "
    return f"{binary} " if os.access(binary, os.X_OK) else f"chmod +x {binary} && {binary} "


def add_to(sub) -> None:
    sp = sub.add_parser("ssp", help="write the closed loop of a scenario as an SSP 1.0 "
                                    "package (plant, controller, signals FMUs)")
    scenario_options(sp)
    sp.add_argument("--out", help="the .ssp file to write")
    sp.add_argument("--ssv", help="also (or only) write every FMU parameter as the scenario "
                                  "runs it to this SSP parameter-values file, which "
                                  "--start-values reads back")
    fmu_options(sp)
    sp.set_defaults(func=cmd_ssp)
