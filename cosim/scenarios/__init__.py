"""Scenarios: what to run, read from TOML into a checked :class:`.scenario.Scenario`.

The reader (:mod:`.scenario`), the durations it parses (:mod:`.durations`), the reference
and demand signals it describes (:mod:`.signals`), start values from a file
(:mod:`.start_values`) and the built-in scenarios (``builtin/*.toml``, ``cosim list``).
Nothing here imports the engine, the results or the studies.
"""
