"""``python -m preflab.cli``: the ``preflab`` command."""

import sys

from preflab.cli import main

sys.exit(main())
