"""``python -m linkadapt``: the ``linkadapt`` command."""

import sys

from linkadapt.study.cli import main

sys.exit(main())
