"""Deprecated alias of gcrsl.ant.policy; kept for one release so checkpoints, caches and user
imports keep working. It is that module itself (the same entry in sys.modules), so every
name, and a patch of one, is shared."""

import sys

from gcrsl.ant import policy

sys.modules[__name__] = policy
