"""``python -m tcallus.cli ...`` = ``tcallus ...``."""
import sys

from . import main

sys.exit(main())
