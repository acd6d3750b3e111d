"""``python -m safecl.cli``: the ``safecl`` command."""

import sys

from safecl.cli import main

sys.exit(main())
