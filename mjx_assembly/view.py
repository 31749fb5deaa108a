"""``python -m mjx_assembly.view``: the viewer's command (``viz.view``) under its documented name."""

from __future__ import annotations

import sys

from mjx_assembly.viz.view import main

if __name__ == "__main__":
    sys.exit(main())
