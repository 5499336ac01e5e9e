"""``build_signals_fmu(out_dir)``: write ``out_dir/ScenarioSignals.fmu`` (reused if up to date)."""
from __future__ import annotations

from pathlib import Path

import fmi_facade
import reservoir

from . import fmu as signals_facade

PACKAGES = [Path(signals_facade.__file__).parent] + [
    Path(p.__file__).parent for p in (reservoir, fmi_facade)]


def build_signals_fmu(out_dir: str | Path, force: bool = False) -> Path:
    from fmi_facade.build import build_if_stale
    cls = signals_facade.ScenarioSignals
    return build_if_stale("signals_fmu.fmu", signals_facade.MODEL_IDENTIFIER,
                          lambda: cls.TABLE, cls.description, PACKAGES, out_dir, force,
                          cls.DIGEST)
