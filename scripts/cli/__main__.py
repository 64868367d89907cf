"""``python -m scripts.cli``: the ``rig`` command without its console script."""

import sys

from scripts.cli.main import main

sys.exit(main())
