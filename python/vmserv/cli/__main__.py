"""``python -m vmserv.cli``: the ``vmserv`` command."""

import sys

from vmserv.cli import main

sys.exit(main())
