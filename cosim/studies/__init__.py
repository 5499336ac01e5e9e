"""Studies: many runs and what they say together.

Monte Carlo sweeps on forked local workers or Dask (:mod:`.sweep`, :mod:`.sweep_plots`,
:mod:`.pool`), the trade-off studies (:mod:`.study`, :mod:`.frontier`, :mod:`.robustness`,
:mod:`.perturbation`), mesh convergence (:mod:`.convergence`), the regression references
(:mod:`.reference`) and the paper's section-4 report (:mod:`.report`). Studies use the
engine; nothing below them imports them but the command line.
"""
