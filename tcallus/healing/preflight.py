"""Moved to :mod:`tcallus.io.preflight` (run planning: the predicted cost of a run,
checked before day 0). This alias keeps ``tcallus.healing.preflight`` importable for one
release: it is the same module object, so monkeypatching either name patches both."""
import sys

from ..io import preflight as _preflight

sys.modules[__name__] = _preflight
