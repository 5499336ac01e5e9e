"""``python -m cosim.cli``: the ``cosim`` command."""
from . import entry

entry()
