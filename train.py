"""Train DMDDPG, MADDPG or DDPG on the shaft-hole assembly task: ``python train.py --help``.

The command line lives in ``mjx_assembly.commands.train``.
"""

import sys

from mjx_assembly.commands.train import main

if __name__ == "__main__":
    sys.exit(main())
