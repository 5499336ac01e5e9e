"""Sampled MIMO super-twisting controller for induced-seismicity control, as a pure law
and as an FMI 2.0 co-simulation FMU (model identifier ``SuperTwistingController``).

Paper: ../shared/paper/induced-seismicity-control.tex, section 3 and appendix A.

Equations (SI: Pa, s, m^3/s; ⌈x⌋^p = |x|^p sign(x) element-wise)
  sigma_u = y_u - r_u,  sigma_R = (y_R - r_R)/(gamma10 R*0)        [Pa]     eq:error
  Q   = W̄ (B0 W̄)^+ [-K1 ⌈sigma⌋^(1/(1-l)) + nu] + W^T (W W^T)^-1 D [m^3/s] eq:Qr
  nu' = -K2 ⌈sigma⌋^((1+l)/(1-l))                                   [Pa/s^2]
  b_ij = +e_ij/(beta0 h A_i) (pressure rows), -e_ij/(beta0 h A_R) (SR row) [Pa/m^3] eq:B01
With no demand rows Q = B0^+ [...] (eq:Q). W Q = D holds to round-off at every step.

Modules
  law         errors, the law and the sampled controller with explicit state (no FMI)
  nominal     B0 from the plant's geometry file, and the checks of eq:constants
  gains       the paper's gains, their units (MPa, day) and the conversion to SI
  weights     W given or optimised: min ||W̄ (B0 W̄)^+|| with entries in [0.8, 1.2]
  saturation  optional |Q_i| <= Q_max with W Q = D kept where feasible
  table, fmu  the FMU's variable table and its thin facade
  build       build_controller_fmu(out_dir) -> Path

Gain units. The paper's K1 = 1.5e-2 and K2 = 1.1e-4 are Levant's K1 = 1.5 sqrt(L),
K2 = 1.1 L with L = 1e-4 MPa/day^2, about 13 MPa/yr^2. That is 3 to 13 times the
Groningen bound on ||dPsibar/dt|| (1 to 5 MPa/yr^2). Hours would be 1e3 times too
large, with strong chatter at daily sampling; years would be 1e4 times too small. In SI,
for l = -1: K1 = 1.736e-4 Pa^(1/2)/s and K2 = 1.474e-8 Pa/s^2. See
:mod:`controller_fmu.gains`.

Sampling. nu is integrated by forward Euler with the sample sigma_k held over the step.
Q(t+H) is computed from the inputs set before doStep(t, H); in initialization mode it
comes from the initial inputs. See :mod:`controller_fmu.law` and :mod:`controller_fmu.fmu`.

Rate limits (off by default). The applied Q is the projection of the command onto
{|Q_i| <= Q_max, W Q = D}. nu is integrated conditionally: while a limit is active, a
step is kept only if it does not push the command further out. If the limits make D
infeasible, Q meets the nearest deliverable demand (bounded least squares of W Q ~ D).
The output demand_residual = W Q - D then shows the shortfall, and limit_active = 1.
"""
