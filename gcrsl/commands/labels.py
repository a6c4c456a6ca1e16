"""`gcrsl labels`: list a label cache's sets, or describe some. The handler imports the
label cache (torch) when it runs, so --help loads no torch."""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def _cmd_labels(args: argparse.Namespace) -> int:
    from gcrsl.labels import CEILING_MARGIN, LabelCache

    if args.cache_dir and "://" not in args.cache_dir and not Path(args.cache_dir).is_dir():
        raise ValueError(f"--cache-dir {args.cache_dir} is not a directory")
    cache = LabelCache(args.cache_dir)  # None: GCRSL_CACHE_DIR, as `gcrsl train` uses
    if not args.keys:  # the list
        rows = [
            {
                "key": m["key"],
                "dataset": m["dataset"],
                "seed": m["seed"],
                "columns": m["vae"]["goals_per_transition"]
                + (m["vae"]["augmented_goals"] if m["vae"]["augment"] != "none" else 0),
                **{k: m["vae"][k] for k in ("augment", "label_precision", "goal_discount")},
                "seconds": round(sum(m["seconds"].values()), 1),
            }
            for m in cache.entries()
        ]
        # sets stopped part way (or being computed now): what the next computation resumes
        partial = [{"key": p["key"], "status": "partial", "vae_trained": p["vae"],
                    "columns_done": p["columns"]} for p in cache.in_progress()]  # fmt: skip
        if args.json:
            print(json.dumps([{**r, "status": "whole"} for r in rows] + partial, sort_keys=True))
            return 0
        if not rows and not partial:
            print(f"no label sets in {cache.uri}")
        for row in rows:
            print("  ".join(f"{k} {v}" for k, v in row.items()))
        for p in partial:
            done = ", ".join(
                f"{name} {c['done']:,} of {c['rows']:,} rows"
                for name, c in p["columns_done"].items()
            )
            vae = "VAE trained" if p["vae_trained"] else "VAE not saved"
            print(f"key {p['key']}  partial: {vae}; {done or 'no labels saved'}")
        return 0
    keys = [cache.resolve_key(prefix) for prefix in args.keys]  # all checked before reading
    described = [cache.load(key).describe() for key in keys]
    if args.json:
        print(json.dumps(described, sort_keys=True))
        return 0
    for d in described:
        print(f"{d['key']}  {d['dataset']}  seed {d['seed']}  augment {d['augment']}")
        print(f"  log p floor {d['log_density_floor']:.3f}  labels {d['label_min']:.3f} .. "
              f"{d['label_max']:.3f}")  # fmt: skip
        for kind in ("hindsight", "augmented"):
            if kind in d:
                k = d[kind]
                pct = "  ".join(f"p{q} {v:.3f}" for q, v in k["log_density_percentiles"].items())
                near = (
                    f"; within {CEILING_MARGIN} of the ceiling {d['log_density_ceiling']:.3f}"
                    f" {k['share_near_ceiling']:.2%}"
                    if "share_near_ceiling" in k
                    else ""
                )
                print(f"  {kind}: {k['labels']} labels; log p {pct}; at the floor "
                      f"{k['share_at_floor']:.2%}{near}")  # fmt: skip
    return 0


def add_labels(p: argparse.ArgumentParser) -> None:
    p.add_argument("keys", nargs="*", metavar="KEY", help="keys or unique key prefixes to describe")
    p.add_argument("--cache-dir", help="the label cache, a path or URI (default: "
                   "GCRSL_CACHE_DIR's; a sweep's is STORAGE/label_cache)")  # fmt: skip
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=_cmd_labels)
