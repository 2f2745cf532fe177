"""``python -m coordinator.cli``: the ``rendezvous`` command."""

import sys

from coordinator.cli import main

sys.exit(main())
