"""``python -m railobs_gateway.cli``: the same as ``railobs-gateway``."""

import sys

from railobs_gateway.cli import main

sys.exit(main())
