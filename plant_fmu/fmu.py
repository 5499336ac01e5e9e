"""ReservoirPlant: the FMI 2.0 co-simulation facade over :class:`ReservoirModel`.

Inputs ``Q[i]`` are held constant over each communication step. Outputs are the model's
state at the end of the step, so no output depends directly on an input (empty output
dependencies). Parameters are ``fixed``: they take effect at
fmi2ExitInitializationMode, where they are validated: each within the physical range
its row declares (:data:`RANGES`), then the model's own conditions.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from fmi_facade import kernels, state_blob
from fmi_facade.slave import StepFailed, TableSlave
from fmi_facade.variables import SECONDS_PER_YEAR, Var, VariableTable
from reservoir.geometry import DEFAULT_GEOMETRY, Geometry, load_geometry
from reservoir.parameters import MAX_REFINEMENT, PRESSURE_LIMIT_MAX, PlantParameters

from .kernel import PlantKernel
from .model import LIMIT_OUTPUTS, NEGLIGIBLE_STEP, PlantState, ReservoirModel

MODEL_IDENTIFIER = "ReservoirPlant"
INITIAL_STATE_FILE = "initial_state.bin"
#: a doStep that would need more backward-Euler sub-steps than this is refused, so an
#: enormous step size cannot hang the host (1e6 daily sub-steps are 2700 years)
MAX_SUBSTEPS = 1_000_000
_P = PlantParameters()

#: Each parameter's physical range, declared as min and max in the modelDescription and
#: refused outside at fmi2ExitInitializationMode. Wide enough for every shipped study
#: (tests/robustness/test_parameter_ranges.py), narrow enough that the model stays right
#: at every corner (same test): with 1e308 for diffusivity, initial_pressure,
#: background_rate or gamma1_max every step used to be non-finite, and a diffusivity
#: beyond ~1e14 m2/s loses the mass matrix to round-off (pressures of 1e-62 Pa).
RANGES = {
    # from tight rock (~1 uD) to the most permeable aquifers (~10 D, stiff rock); at 1e4
    # a sub-step of ten years keeps a closed reservoir uniform to 1e-10
    "diffusivity": dict(min=1e-6, max=1e4),
    # from stiff rock to gas at 1 MPa (1/p)
    "compressibility": dict(min=1e-12, max=1e-6),
    "thickness": dict(min=1.0, max=1e4),
    # 1/(A sigma) with A sigma from 1 kPa to 1 GPa: 1e-3 .. 1e3 1/MPa
    "gamma1_max": dict(min=1e-9, max=1e-3),
    # a characteristic number of events from 0.01 to 1e8
    "gamma2": dict(min=1e-8, max=1e2),
    # 3e-7 .. 3e5 events/yr
    "background_rate": dict(min=1e-14, max=1e-2),
    # absolute pressures, as the pressure limits
    "initial_pressure": dict(min=0.0, max=PRESSURE_LIMIT_MAX),
    "refinement": dict(min=0, max=MAX_REFINEMENT),
    # below NEGLIGIBLE_STEP / MAX_SUBSTEPS = 1e-9 s no step could move the state; ten
    # years bound c_hy dt, with the diffusivity's bound, where the solve is exact
    "max_step": dict(min=NEGLIGIBLE_STEP / MAX_SUBSTEPS, max=10 * SECONDS_PER_YEAR),
    # a width from 47 m to 471 km: from one point to the whole field
    "density_width_scale": dict(min=1e-2, max=1e2),
    "u_lower": dict(min=0.0, max=PRESSURE_LIMIT_MAX),
    "u_upper": dict(min=0.0, max=PRESSURE_LIMIT_MAX),
}


def plant_table(geometry: Geometry) -> VariableTable:
    par = dict(causality="parameter", variability="fixed")
    rows = [
        Var("diffusivity", unit="m2/s", display_unit="km2/h", start=_P.diffusivity,
            **RANGES["diffusivity"],
            description="hydraulic diffusivity c_hy (paper 4.4e-2 km2/h)", **par),
        Var("compressibility", unit="1/Pa", display_unit="1/MPa", start=_P.compressibility,
            **RANGES["compressibility"],
            description="mixture compressibility beta (paper 5.7e-4 1/MPa)", **par),
        Var("thickness", unit="m", start=_P.thickness, **RANGES["thickness"],
            description="reservoir thickness h of the depth average", **par),
        Var("gamma1_max", unit="1/Pa", display_unit="1/MPa", start=_P.gamma1_max,
            **RANGES["gamma1_max"],
            description="gamma_1^M in gamma_1(x) = gamma_1^M d(x) (paper 4.7 1/MPa)", **par),
        Var("gamma2", unit="1", start=_P.gamma2, **RANGES["gamma2"],
            description="gamma_2, inverse characteristic number of events [1/event]", **par),
        Var("background_rate", unit="1/s", display_unit="events/yr", start=_P.background_rate,
            **RANGES["background_rate"],
            description="background seismicity rate R* (paper 0.99 events/yr)", **par),
        Var("initial_pressure", unit="Pa", display_unit="MPa", start=_P.initial_pressure,
            **RANGES["initial_pressure"], description="uniform initial pressure u^0", **par),
        Var("refinement", unit="1", type="Integer", start=_P.refinement, **RANGES["refinement"],
            description="mesh refinement level; each level splits every triangle into four",
            **par),
        Var("max_step", unit="s", display_unit="d", start=_P.max_step, **RANGES["max_step"],
            description="largest internal time step", **par),
        Var("density_width_scale", unit="1", start=_P.density_width_scale,
            **RANGES["density_width_scale"],
            description="multiplies the width of the event density d(x) (its spatial scale)",
            **par),
        Var("u_lower", unit="Pa", display_unit="MPa", start=_P.u_lower, **RANGES["u_lower"],
            description="lower pressure limit (0 = zero absolute "
            "pressure): area_below reports the field below it; no effect on the dynamics",
            **par),
        Var("u_upper", unit="Pa", display_unit="MPa", start=_P.u_upper, **RANGES["u_upper"],
            description="upper pressure limit (default the virgin "
            "pressure, 35 MPa): area_above reports the field above it; no effect on the "
            "dynamics; must exceed u_lower", **par),
    ]
    rows += [Var(f"Q[{i + 1}]", causality="input", variability="continuous", unit="m3/s",
                 display_unit="Mm3/yr", start=0.0,
                 description=f"reservoir volume flux of well {name} (positive = injection)")
             for i, name in enumerate(geometry.well_names)]
    out = dict(causality="output", variability="continuous", depends_on=())
    for k, region in enumerate(geometry.pressure_regions):
        rows.append(Var(f"y_u[{k + 1}]", unit="Pa", display_unit="MPa",
                        initial_depends_on=("initial_pressure",),
                        description=f"average pressure over region {region.name}", **out))
    where = "given in the geometry file" if geometry.explicit_seismicity_region else \
        "complement of the pressure regions"
    rows += [
        Var("y_R[1]", unit="1/s", display_unit="events/yr", initial_depends_on=("background_rate",),
            description=f"average seismicity rate over the {geometry.seismicity_region_name} "
                        f"region ({where})", **out),
        Var("u_mean", unit="Pa", display_unit="MPa", initial_depends_on=("initial_pressure",),
            description="reservoir-average pressure", **out),
        Var("R_mean", unit="1/s", display_unit="events/yr", initial_depends_on=("background_rate",),
            description="reservoir-average seismicity rate", **out),
        Var("events", unit="1", initial_depends_on=(),
            description="cumulative number of events since the plant's seismicity clock "
                        "started (its start, or R = R* at the scenario's start; a spun-up "
                        "plant with the history start counts from 1963): the time integral "
                        "of R_mean. A run's own events are its last minus first value", **out),
    ]
    rows += [Var(f"events_region[{i + 1}]", unit="1", initial_depends_on=(),
                 description=f"the share of events from region {name}: (A_i/A) times the "
                             f"time integral of its average seismicity rate", **out)
             for i, name in enumerate(geometry.event_region_names)]
    rows += [
        Var("u_min", unit="Pa", display_unit="MPa", initial_depends_on=("initial_pressure",),
            description="smallest nodal pressure: the minimum of the P1 pressure field",
            **out),
        Var("u_max", unit="Pa", display_unit="MPa", initial_depends_on=("initial_pressure",),
            description="largest nodal pressure: the maximum of the P1 pressure field",
            **out),
        Var("area_below", unit="m2", display_unit="km2",
            initial_depends_on=("initial_pressure", "u_lower"),
            description="area where the P1 pressure field is below u_lower (exact per "
                        "triangle; 0 while u_min >= u_lower)", **out),
        Var("area_above", unit="m2", display_unit="km2",
            initial_depends_on=("initial_pressure", "u_upper"),
            description="area where the P1 pressure field is above u_upper (exact per "
                        "triangle; 0 while u_max <= u_upper)", **out),
    ]
    return VariableTable(rows)


_GEOMETRY = load_geometry(DEFAULT_GEOMETRY)
_BY_DIGEST: dict = {}


def _geometry_of(raw: bytes) -> Geometry:
    """The geometry parsed from a file's bytes, once per process (so the discretisation
    caches, keyed by the geometry object, are reused)."""
    import hashlib
    from reservoir.geometry import parse_geometry
    digest = hashlib.sha256(raw).hexdigest()
    if digest not in _BY_DIGEST:
        _BY_DIGEST[digest] = parse_geometry(raw)
    return _BY_DIGEST[digest]
PARAMETER_NAMES = ("diffusivity", "compressibility", "thickness", "gamma1_max", "gamma2",
                   "background_rate", "initial_pressure", "refinement", "max_step",
                   "density_width_scale", "u_lower", "u_upper")


class ReservoirPlant(TableSlave):
    TABLE = plant_table(_GEOMETRY)
    DIGEST = _GEOMETRY.digest
    GEOMETRY = _GEOMETRY

    @classmethod
    def for_geometry(cls, raw: str | bytes) -> type:
        """This facade for the geometry file whose text is ``raw`` (an FMU built for a
        geometry other than the installed one carries it in its script)."""
        geometry = _geometry_of(raw.encode("utf-8") if isinstance(raw, str) else raw)
        return type(cls.__name__, (cls,), {"TABLE": plant_table(geometry),
                                           "DIGEST": geometry.digest, "GEOMETRY": geometry})
    author = "induced-seismicity co-simulation toolkit"
    description = "Depth-averaged reservoir pressure diffusion with a logistic seismicity rate"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        t = self.TABLE
        self._param_vrs = [t.vr(n) for n in PARAMETER_NAMES]
        self._q_vrs = t.index_of(t.vrs("Q"))
        first_out = t.vr("y_u[1]")
        g = self.GEOMETRY
        self._out_vrs = t.index_of(range(first_out, first_out + g.n_pressure_regions + 4
                                         + len(g.event_region_names) + len(LIMIT_OUTPUTS)))
        self.model: ReservoirModel | None = None

    def _parameters(self) -> PlantParameters:
        values = dict(zip(PARAMETER_NAMES, self.values[self._param_vrs].tolist()))
        level = values["refinement"]
        values["refinement"] = int(level) if float(level).is_integer() else level
        return PlantParameters(**values)

    def build(self) -> None:
        params = self._parameters()
        if self.model is None or self.model.params != params:
            self.model = ReservoirModel(params, self.GEOMETRY)
            step = self.kernel_step("plant_step")
            kernel = None if step is None else PlantKernel(
                self.model, self.values, self.references(self._q_vrs),
                self.references(self._out_vrs), step)
            self.offer_kernel(kernels.PLANT, kernel)
            self._initial_state_from_resources()

    def _initial_state_from_resources(self) -> None:
        """A copy of this FMU with ``resources/initial_state.bin`` (a serialised state of
        ours; ``cosim ssp`` writes the spun-up plant there) starts from that state's
        fields instead of the uniform initial pressure: hosts without
        fmi2SetFMUstate can then run the scenario from its spin-up."""
        path = Path(self.resources or ".") / INITIAL_STATE_FILE
        if not path.is_file():
            return
        arrays = state_blob.decode(path.read_bytes(), type(self).__name__, self.DIGEST)
        self.restore_arrays(arrays)

    def initial_outputs(self) -> None:
        self._write_outputs()

    def _write_outputs(self) -> None:
        """The outputs of the state, computed as the steps compute them."""
        if self.kernel is not None:
            self.kernel.write_outputs()
        else:
            self.values[self._out_vrs] = self.model.outputs()

    def advance(self, t: float, h: float) -> str | None:
        # (numpy's warnings: the model silences its own)
        n, _ = self.model.substeps(h)
        if n > MAX_SUBSTEPS:
            return (f"a step of {h:.6g} s needs {n:.3g} sub-steps of max_step = "
                    f"{self.model.params.max_step:g} s (at most {MAX_SUBSTEPS}); take "
                    f"shorter steps or raise max_step")
        Q = self.values[self._q_vrs]
        if h < NEGLIGIBLE_STEP:  # changes nothing and never looks at Q
            stepped = True
        elif self.kernel is not None:  # which commits the outputs with the state
            stepped = self.kernel.step(h) == kernels.OK
        else:
            stepped = self.model.step(Q, h)
            if stepped:
                self.values[self._out_vrs] = self.model.last_outputs
        if stepped and (h >= NEGLIGIBLE_STEP or np.isfinite(Q).all()):
            return None
        # a non-finite Q makes the outputs non-finite, so it is looked for only here
        if not np.isfinite(Q).all():
            i = np.flatnonzero(~np.isfinite(Q))[0]
            return f"input Q[{i + 1}] = {Q[i]} is not finite"
        return StepFailed(f"the step from t = {t / SECONDS_PER_YEAR:.6g} yr with these "
                          f"inputs gives non-finite pressures or rates")

    def model_arrays(self) -> dict[str, np.ndarray]:
        if self.kernel is not None:
            s = self.kernel.state
            return {"u": s.u, "R": s.R, "events": np.array(s.events),
                    "events_region": s.events_region, "node_events": s.node_events}
        s = self.model.state
        return {"u": s.u.copy(), "R": s.R.copy(), "events": np.array(s.events),
                "events_region": self.model.outputs()[self.model.events_index + 1:
                                                      self.model.limits_index],
                "node_events": np.zeros_like(s.u) if s.node_events is None
                else s.node_events.copy()}

    def restore_arrays(self, arrays) -> None:
        n = self.model.disc.n_nodes
        if arrays["u"].shape != (n,) or arrays["R"].shape != (n,):
            raise ValueError(f"state fields have {arrays['u'].shape[0]} nodes, the mesh {n}")
        by_region, by_node = arrays.get("events_region"), arrays.get("node_events")
        if by_node is not None and by_node.shape != (n,):
            raise ValueError(f"state node_events has {by_node.shape[0]} nodes, the mesh {n}")
        self.model.state = PlantState(u=arrays["u"].copy(), R=arrays["R"].copy(),
                                      events=float(arrays["events"]),
                                      events_region=None if by_region is None
                                      else by_region.copy(),
                                      node_events=None if by_node is None
                                      else by_node.copy())
        if self.kernel is not None:
            self.kernel.state = self.model.state
        self._write_outputs()
