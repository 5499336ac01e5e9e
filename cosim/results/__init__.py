"""Results: what a run gives and how it is kept and shown.

:class:`.result.Result` and its :class:`.table.Table`, the observers that see every row
(:mod:`.observers`: the recorder, results.csv's writer through :mod:`.row_writer`, the
progress), the loop's metrics (:mod:`.metrics`), the recorded columns (:mod:`.outputs`),
the date column (:mod:`.dates`), the event map (:mod:`.event_map`) and the figures
(:mod:`.plots`, :mod:`.map_figure`, :mod:`.figure_workers`).

The results never import the engine (``tests/test_imports.py``): a results folder is read,
redrawn and compared without an FMU.
"""
