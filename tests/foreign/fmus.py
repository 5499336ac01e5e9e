"""FMUs we did not build with our stack, made by the tests: a PI controller in C against
the FMI 2.0 headers fmpy installs, the same law as a pythonfmu FMU that does not use our
fmi_facade, and a reduced plant (one tank per region) in pythonfmu; with the numpy twin
of the PI law on :class:`ReservoirModel` that the runs are checked against."""
from __future__ import annotations

import os
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

import numpy as np

HERE = Path(__file__).parent
GUID = "{8c4e810f-3df3-4a00-8276-176fa3c9d000}"
KP, KI = 1e-6, 1e-13  # m3/s per Pa, m3/s per Pa s: a 26-day proportional time constant


def well_regions(regions) -> list[int]:
    """The pressure region of each well (-1: none), from the loop's incidence."""
    m_u = regions.m - 1
    out = []
    for j in range(regions.n):
        held = np.flatnonzero(regions.incidence[:m_u, j])
        out.append(int(held[0]) if held.size else -1)
    return out


def _ports(m_u: int, n: int, measured: str, unit: str = "Pa") -> list[tuple[str, str, str]]:
    """(name, causality, unit) in value-reference order (pi_controller.c's enum)."""
    return [(f"{measured}[{i + 1}]", "input", unit) for i in range(m_u)] \
        + [("y_R[1]", "input", "1/s")] \
        + [(f"r_u[{i + 1}]", "input", "Pa") for i in range(m_u)] \
        + [("r_R[1]", "input", "1/s"), ("D[1]", "input", "m3/s")] \
        + [(f"Q[{j + 1}]", "output", "m3/s") for j in range(n)]


def model_description(identifier: str, ports, parameters) -> str:
    units = sorted({u for _, _, u in ports} | {u for _, _, u in parameters})
    rows, outputs = [], []
    starts = {"Kp": KP, "Ki": KI}
    for vr, (name, causality, unit) in enumerate(ports + parameters):
        extra = ' initial="calculated"' if causality == "output" else ""
        start = "" if causality == "output" else f' start="{starts.get(name, 0.0)!r}"'
        variability = "fixed" if causality == "parameter" else "continuous"
        rows.append(f'    <ScalarVariable name="{name}" valueReference="{vr}" '
                    f'causality="{causality}" variability="{variability}"{extra}>'
                    f'<Real unit="{unit}"{start}/></ScalarVariable>')
        if causality == "output":
            outputs.append(f'      <Unknown index="{vr + 1}"/>')
    return textwrap.dedent(f"""\
        <?xml version="1.0" encoding="UTF-8"?>
        <fmiModelDescription fmiVersion="2.0" modelName="{identifier}" guid="{GUID}"
          generationTool="the tests (outside our stack)" variableNamingConvention="structured">
          <CoSimulation modelIdentifier="{identifier}" canHandleVariableCommunicationStepSize="true"/>
          <UnitDefinitions>
        """) + "\n".join(f'    <Unit name="{u}"/>' for u in units) + textwrap.dedent("""
          </UnitDefinitions>
          <ModelVariables>
        """) + "\n".join(rows) + textwrap.dedent("""
          </ModelVariables>
          <ModelStructure>
            <Outputs>
        """) + "\n".join(outputs) + textwrap.dedent("""
            </Outputs>
          </ModelStructure>
        </fmiModelDescription>
        """)


def c_pi_fmu(folder: Path, regions, measured: str = "p_meas", unit: str = "Pa") -> Path:
    """PiController.fmu: tests/foreign/pi_controller.c compiled for ``regions``, its
    measured pressures named ``measured[i]`` and declared in ``unit``."""
    import fmpy
    m_u, n = regions.m - 1, regions.n
    headers = Path(fmpy.__file__).parent / "c-code"
    folder.mkdir(parents=True, exist_ok=True)
    binary = folder / "PiController.so"
    subprocess.run(["cc", "-shared", "-fPIC", "-O2", "-o", str(binary), str(HERE / "pi_controller.c"),
                    f"-I{headers}", f"-DN_REGIONS={m_u}", f"-DN_WELLS={n}",
                    "-DWELL_REGIONS={" + ",".join(map(str, well_regions(regions))) + "}"],
                   check=True, capture_output=True)
    fmu = folder / "PiController.fmu"
    parameters = [("Kp", "parameter", "m3/(s.Pa)"), ("Ki", "parameter", "m3/(s2.Pa)")]
    with zipfile.ZipFile(fmu, "w") as z:
        z.writestr("modelDescription.xml",
                   model_description("PiController", _ports(m_u, n, measured, unit),
                                     parameters))
        z.write(binary, "binaries/linux64/PiController.so")
    return fmu


PYTHON_PI = '''
"""The PI law of pi_controller.c as a pythonfmu FMU that does not use our fmi_facade."""
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real

M_U, REGION_OF = {m_u}, {region_of}


class PythonPi(Fmi2Slave):
    author = "the tests"
    description = "decentralised PI per region with a demand split"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.v = {{}}
        self.integral = [0.0] * M_U
        self.Kp, self.Ki = {kp!r}, {ki!r}
        for name in ([f"y_u[{{i + 1}}]" for i in range(M_U)] + ["y_R[1]"]
                     + [f"r_u[{{i + 1}}]" for i in range(M_U)] + ["r_R[1]", "D[1]"]):
            self.v[name] = 0.0
            self.register_variable(Real(name, causality=Fmi2Causality.input, start=0.0,
                                        getter=self._get(name), setter=self._set(name)))
        for j in range(len(REGION_OF)):
            self.register_variable(Real(f"Q[{{j + 1}}]", causality=Fmi2Causality.output,
                                        getter=self._q(j)))
        for name in ("Kp", "Ki"):
            self.register_variable(Real(name, causality=Fmi2Causality.parameter,
                                        variability=Fmi2Variability.fixed))

    def _get(self, name):
        return lambda: self.v[name]

    def _set(self, name):
        def set(value):
            self.v[name] = value
        return set

    def _q(self, j):
        return lambda: self.Q()[j]

    def Q(self):
        e = [self.v[f"r_u[{{i + 1}}]"] - self.v[f"y_u[{{i + 1}}]"] for i in range(M_U)]
        v = [self.Kp * e[i] + self.Ki * self.integral[i] for i in range(M_U)]
        n, total = len(REGION_OF), 0.0
        for x in v:
            total += x
        count = [REGION_OF.count(i) for i in range(M_U)]
        out = []
        for j in range(n):
            q = self.v["D[1]"] / n - total / n
            if REGION_OF[j] >= 0:
                q += v[REGION_OF[j]] / count[REGION_OF[j]]
            out.append(q)
        return out

    def do_step(self, t, h):
        for i in range(M_U):
            self.integral[i] += (self.v[f"r_u[{{i + 1}}]"] - self.v[f"y_u[{{i + 1}}]"]) * h
        return True
'''

TANKS = '''
"""A reduced plant: one tank per pressure region, dp_i/dt = sum of its wells' Q / C_i,
and the seismicity rate held at R* (no seismicity model): a plant that is not ours."""
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real

REGION_OF, CAPACITY, P0, R_STAR = {region_of}, {capacity}, {p0!r}, {r_star!r}


class TankPlant(Fmi2Slave):
    author = "the tests"
    description = "one tank per region"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.Q = [0.0] * len(REGION_OF)
        self.p = [P0] * len(CAPACITY)
        for j in range(len(REGION_OF)):
            self.register_variable(Real(f"Q[{{j + 1}}]", causality=Fmi2Causality.input,
                                        start=0.0, getter=self._getq(j), setter=self._setq(j)))
        for i in range(len(CAPACITY)):
            self.register_variable(Real(f"y_u[{{i + 1}}]", causality=Fmi2Causality.output,
                                        getter=self._getp(i)))
        self.register_variable(Real("y_R[1]", causality=Fmi2Causality.output,
                                    getter=lambda: R_STAR))

    def _getq(self, j):
        return lambda: self.Q[j]

    def _setq(self, j):
        def set(value):
            self.Q[j] = value
        return set

    def _getp(self, i):
        return lambda: self.p[i]

    def do_step(self, t, h):
        for j, i in enumerate(REGION_OF):
            if i >= 0:
                self.p[i] += self.Q[j] * h / CAPACITY[i]
        return True
'''


def pythonfmu_fmu(folder: Path, name: str, text: str) -> Path:
    """``text`` (a pythonfmu slave class ``name``) built with pythonfmu's own builder."""
    folder.mkdir(parents=True, exist_ok=True)
    script = folder / f"{name}.py"
    script.write_text(text)
    env = {**os.environ, "PYTHONPATH": ""}
    subprocess.run([sys.executable, "-m", "pythonfmu", "build", "-f", str(script), "-d",
                    str(folder)], check=True, capture_output=True, cwd=folder, env=env)
    return folder / f"{name}.fmu"


def python_pi_fmu(folder: Path, regions) -> Path:
    return pythonfmu_fmu(folder, "PythonPi", PYTHON_PI.format(
        m_u=regions.m - 1, region_of=well_regions(regions), kp=KP, ki=KI))


def tank_plant_fmu(folder: Path, regions, storage_per_area: float, p0: float,
                   r_star: float) -> Path:
    capacity = [float(storage_per_area * a) for a in regions.area[:regions.m - 1]]
    return pythonfmu_fmu(folder, "TankPlant", TANKS.format(
        region_of=well_regions(regions), capacity=capacity, p0=p0, r_star=r_star))


def pi_reference(setup, r_u: np.ndarray, D: np.ndarray):
    """The PI law on the pure plant from the scenario's spun-up state, fed the run's own
    references and demand (r_u (n+1, m_u), D (n+1,)): (Q (n+1, n_wells), y_u (n+1, m_u))."""
    from cosim.engine.spinup import spin_up_pure
    from plant_fmu.model import ReservoirModel
    spin = spin_up_pure(setup, baseline=False)
    model = ReservoirModel(setup.plant_params, setup.geometry)
    if spin.state is not None:
        model.state = spin.state
    region_of = np.array(well_regions(setup.regions))
    m_u, n = setup.regions.m - 1, setup.regions.n
    count = np.array([np.sum(region_of == i) for i in range(m_u)])
    integral = np.zeros(m_u)

    def law(e, d):
        v = KP * e + KI * integral
        q = np.full(n, d / n - v.sum() / n)
        held = region_of >= 0
        q[held] += (v / count)[region_of[held]]
        return q
    y = model.region_pressures()
    Q, Y = [law(r_u[0] - y, D[0])], [y]
    for k in range(1, len(D)):
        assert model.step(Q[-1], setup.step)
        y = model.region_pressures()
        integral += (r_u[k] - y) * setup.step
        Q.append(law(r_u[k] - y, D[k]))
        Y.append(y)
    return np.array(Q), np.array(Y)
