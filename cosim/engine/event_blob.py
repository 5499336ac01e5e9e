"""The plant FMU's event map (:class:`cosim.results.event_map.EventMap`) out of its
serialised state: the FMU has no output for a field, so the engine reads node_events
from the state it exports at the end of a run."""
from __future__ import annotations

from fmi_facade import state_blob
from reservoir.regions import output_regions

from ..results.event_map import STATE_ARRAY, EventMap, geometry_bytes
from .fmus import model_identifier


def from_blob(blob: bytes, geometry, refinement: int, since_s: float, until_s: float
              ) -> EventMap | None:
    """The map in a serialised plant state (None if the state has none: another FMU's)."""
    digest = output_regions(str(geometry)).digest if geometry else output_regions().digest
    try:
        arrays = state_blob.decode(blob, model_identifier("ReservoirPlant", geometry), digest)
    except state_blob.StateBlobError:
        return None
    if STATE_ARRAY not in arrays:
        return None
    return EventMap(arrays[STATE_ARRAY], geometry_bytes(geometry), int(refinement),
                    float(since_s), float(until_s))
