"""The commands of `gcrsl` (gcrsl.cli): each module holds one command's options
(`add_<name>`) and its handler."""
