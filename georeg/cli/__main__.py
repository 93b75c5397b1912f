"""``python -m georeg.cli``: the same as the ``georeg`` console script."""

import sys

from . import main

sys.exit(main())
