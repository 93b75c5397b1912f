"""``python -m georeg``: the same as the ``georeg`` console script (and ``python -m
georeg.cli``)."""

import sys

from .cli import main

sys.exit(main())
