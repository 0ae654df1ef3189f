"""``python -m rlhp.cli``: the same as the ``rlhp`` command."""

import sys

from rlhp.cli import main

sys.exit(main())
