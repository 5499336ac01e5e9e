"""The reservoir domain shared by the plant, the controller and the signals FMUs.

Nothing here knows about FMI: it is the geometry of the Groningen case study (one TOML
file, lengths in km), its P1 mesh and finite-element matrices, the output regions of
eq:output, the plant's physical parameters and the production history, all in SI units
(:mod:`reservoir.units`).

  geometry    outline, wells, pressure regions, event density d(x) (``data/groningen.toml``)
  mesh        the triangulation that resolves regions and well supports
  fem         M, K, F and the region weights (paper appendix B)
  regions     the output regions as B0 needs them (areas, well incidence)
  parameters  c_hy [m^2/s], beta [1/Pa], h [m], gamma1^M [1/Pa], gamma2, R* [1/s], ...
  production  the historical extraction f(t), its well-flux schedule, the catalogue window
  units       seconds per year/day/hour, MPa, km
"""
