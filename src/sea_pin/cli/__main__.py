"""``python -m sea_pin.cli``: the ``sea-pin`` command."""

import sys

from . import main

sys.exit(main())
