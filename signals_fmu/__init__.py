"""A table source as an FMI 2.0 co-simulation FMU (model identifier ``ScenarioSignals``):
the scenario's references and demand, for hosts that run the closed loop from an SSP.

Outputs ``r_u[1..5]`` [Pa], ``r_R[1]`` [1/s], ``D[1..2]`` [m^3/s] and the feedforward
``Q_ff[1..29]`` [m^3/s] (0 for a scenario without one), piecewise constant in
time from ``resources/signals.csv`` (``time`` in s on the FMU clock, then one column per
output): in initialization mode the FMU outputs the first row; from then on, at time t,
the last row whose time is <= t. ``cosim ssp`` writes the table; see :mod:`cosim.engine.ssp` for
why its rows lead the communication grid by one step.
"""
