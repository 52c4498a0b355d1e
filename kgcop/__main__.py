"""``python -m kgcop`` is the ``kgcop`` command."""
import sys

from kgcop.cli import main

sys.exit(main())
