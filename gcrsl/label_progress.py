"""Deprecated alias of gcrsl.labels.progress; kept for one release so checkpoints, caches
and user imports keep working. It is that module itself (the same entry in sys.modules),
so every name, and a patch of one, is shared."""

import sys

from gcrsl.labels import progress

sys.modules[__name__] = progress
