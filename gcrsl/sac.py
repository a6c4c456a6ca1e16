"""Deprecated alias of gcrsl.ant.sac; kept for one release so checkpoints, caches and user
imports keep working. It is that module itself (the same entry in sys.modules), so every
name, and a patch of one, is shared."""

import sys

from gcrsl.ant import sac

sys.modules[__name__] = sac
