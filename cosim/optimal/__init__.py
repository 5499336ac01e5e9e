"""Seismicity-optimal operation: the events of a well schedule, certified lower bounds on
them, and the schedule that minimises them while the physical demand is met.

Plain numpy/scipy on the plant's own matrices (no FMI); ``cosim optimise`` is the command
(:mod:`cosim.engine.optimise`). The modules, each with its equations:

  problem   the plant as an affine map Q -> u (backward Euler, diagonal in the
            generalised eigenvectors of K and M), and its adjoint
  events    E(Q) = events0 + sum_n w_n (1/gamma2) ln(1 + gamma2 R0_n sum_s dt e^{A_sn}
            psi(g_sn)), exact for the plant's sub-steps and convex in Q; its gradient
  bound     the per-step Jensen dual (any schedule that meets the demand), its form with
            pressure limits, and the linearisation bound with well-rate limits
  schedule  the optimal block schedule (L-BFGS, or spectral projected gradient with a
            well-rate limit; an augmented Lagrangian for the pressure limits)

Units are SI: Q in m^3/s of reservoir volume, u in Pa, t in s, events counted.
These modules are kept out of plant_fmu so that the FMUs neither carry nor rebuild for
them.
"""
