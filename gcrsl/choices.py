"""The names that configs and the command line accept, in a module that imports nothing
heavy, so that `gcrsl --help` and argument errors answer before torch loads. The modules
that own each concept re-export them."""

from __future__ import annotations

ALGOS = ("rvs", "dt", "gcreinsl-rvs", "gcreinsl-dt")  # gcrsl.algos
AUGMENTATIONS = ("none", "sgda", "tgda")  # gcrsl.goals: hindsight only, swapped, temporal
DEVICES = ("auto", "cpu", "cuda")  # gcrsl.compute
FORMATS = ("fp32", "bf16")  # gcrsl.compute: the number formats a run computes in
PRECISIONS = ("auto", *FORMATS)  # what a config accepts; auto resolves to one of FORMATS
DEFAULT_TRANSITIONS = 1_000_000  # gcrsl.datasets: transitions of a collected dataset
