"""Evaluate trained policies (or the scripted expert) the way the paper tests them:
``python eval.py --help``.

The command line lives in ``mjx_assembly.commands.eval``.
"""

import sys

from mjx_assembly.commands.eval import main

if __name__ == "__main__":
    sys.exit(main())
