"""``python -m flightjax`` is the ``flightjax`` command."""

import sys

from ._cli import main

sys.exit(main())
