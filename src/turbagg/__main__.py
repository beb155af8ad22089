"""``python -m turbagg``: the ``turbagg`` command."""
import sys

from turbagg.cli import main

sys.exit(main())
