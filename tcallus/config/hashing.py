"""The configuration hash: what identifies the configuration of a run folder.

``hash = sha256(json({"format": HASH_FORMAT, "changed": {key: value}}))`` over
the keys whose value differs from its default (canonical values, lists as
lists, keys sorted). A key added with a default therefore leaves every hash
unchanged, and a configuration that sets nothing has the same hash in every
release. A changed default does not change the hash of a fresh configuration
that relies on it, but it does change the hash recomputed for a run folder
made before: its config.toml stores every key, so the old default now differs
from the new one and counts as changed (the folder is not taken as finished).

Folders written before this format (tcallus <= 7558555: sha256 of every key,
defaults included) store a hash of another format: such a stored string is
not compared. A folder is recognised by the hash recomputed from its own
``config.toml`` (read with the current schema, renamed keys migrated and
missing keys taking their defaults: :func:`tcallus.config.load_run_config`);
a stored hash is only compared when the folder records
``config_hash_format == HASH_FORMAT`` next to it (``summary.json``, the
checkpoint). See :func:`stored_hash_matches`.
"""
from __future__ import annotations

import hashlib
import json
from typing import Any, Mapping

__all__ = ["HASH_FORMAT", "config_hash", "stored_hash_matches"]

#: version of the hash's definition (1: every key, before it was recorded)
HASH_FORMAT = 2


def _plain(v: Any) -> Any:
    return list(v) if isinstance(v, tuple) else v


def config_hash(changed: Mapping[str, Any]) -> str:
    """sha256 (hex) of the format and the ``{section.key: value}`` that differ
    from the defaults."""
    doc = {"format": HASH_FORMAT, "changed": {k: _plain(v) for k, v in changed.items()}}
    text = json.dumps(doc, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def stored_hash_matches(stored: str | None, stored_format: Any, expected: str) -> bool:
    """Whether a hash stored in a folder (with the format recorded next to it)
    agrees with ``expected``: True when it is of another format (an older
    folder: its ``config.toml`` decides) or absent, else whether it is equal."""
    try:
        same_format = int(stored_format) == HASH_FORMAT
    except (TypeError, ValueError):
        same_format = False
    return stored is None or not same_format or str(stored) == expected
