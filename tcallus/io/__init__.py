"""Run-folder infrastructure: the one-writer lock (:mod:`tcallus.io.lock`) and
the signal handling of entry points (:mod:`tcallus.io.signals`)."""
