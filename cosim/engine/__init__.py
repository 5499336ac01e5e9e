"""The engine: what runs a scenario.

The master and its FMU plumbing (:mod:`.master`, :mod:`.fmu_instance`, :mod:`.connections`,
:mod:`.compat`, :mod:`.fmi_log`, :mod:`.foreign`), where the FMUs come from (:mod:`.fmus`,
:mod:`.fmu_info`, :mod:`.fmu_docs`), the set-up of a closed loop (:mod:`.closed_loop`), the
spin-up and its cache (:mod:`.spinup`, :mod:`.cache`), the runs (:mod:`.simulation`,
:mod:`.open_loop`, :mod:`.inprocess`, :mod:`.feedforward`), checkpoints and results folders
(:mod:`.checkpoint`, :mod:`.folder`, :mod:`.output_lock`) and the SSP export (:mod:`.ssp`).

The engine imports :mod:`cosim.scenarios`, :mod:`cosim.results` and :mod:`cosim.optimal`
(a feedforward scenario designs its schedule), never :mod:`cosim.studies` or
:mod:`cosim.cli` (``tests/test_imports.py``).
"""
