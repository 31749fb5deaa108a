"""Rebuild an exported policy's ``checkpoints/<step>/`` from its ``actor.npz``.

    python benchmarks/rebuild_actor_checkpoint.py EXPORT_DIR

An export (``python -m mjx_assembly.eval.export``) holds the evaluated actor twice: as an orbax
checkpoint that eval.py loads and as ``actor.npz`` for numpy alone. When a device call returns only
the small files (its file-count limit dropped the orbax folder), the checkpoint is rebuilt here from
the numpy arrays, with the step that ``policy.json`` names. The rebuilt checkpoint is then loaded
the way eval.py loads it and compared with the arrays, bit for bit.
"""

from __future__ import annotations

import argparse
import json
import os
import sys

import numpy as np

from mjx_assembly.eval.export import read_numpy_actor
from mjx_assembly.eval.policies import load_run
from mjx_assembly.train.checkpoint import save_actor


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("export_dir")
    args = p.parse_args(argv)
    with open(os.path.join(args.export_dir, "policy.json")) as f:
        step = int(json.load(f)["checkpoint_step"])
    params = read_numpy_actor(args.export_dir)
    ckpt = os.path.join(args.export_dir, "checkpoints")
    if os.path.isdir(os.path.join(ckpt, str(step))):
        sys.exit(f"{ckpt}/{step} exists already")
    save_actor(ckpt, step, params)
    run = load_run(args.export_dir)
    got = run.actor_params["params"]["MLP_0"]
    for layer, leaves in params["params"]["MLP_0"].items():
        for leaf, want in leaves.items():
            if not np.array_equal(np.asarray(got[layer][leaf]), want):
                sys.exit(f"{layer}/{leaf}: the rebuilt checkpoint differs from actor.npz")
    print(f"rebuilt {ckpt}/{step} from actor.npz; loads as eval.py loads it and equals the arrays")
    return 0


if __name__ == "__main__":
    sys.exit(main())
