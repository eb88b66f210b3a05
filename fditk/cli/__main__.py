"""``python -m fditk.cli``."""
import sys

from fditk.cli import main

sys.exit(main())
