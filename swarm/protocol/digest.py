"""What a step frame carries in place of a payload too large to carry: a digest of it.

A payload over its kind's size limit (``swarm/protocol/limits.py``) is counted and not
applied; the step frame's entry for it, and so the log, holds this instead of the payload:

    {"v": 2, "digest": {"size": <bytes>, "sha256": <hex>, "head": <its first 32 bytes>}}

so the log says what was heard (and lets it be matched against a capture) without growing by
the payload's size.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

import msgpack

from swarm.protocol.messages import FORMAT_VERSION

HEAD_BYTES = 32


@dataclass(frozen=True, slots=True)
class PayloadDigest:
    size: int
    sha256: str
    head: bytes

    @classmethod
    def of(cls, payload: bytes) -> PayloadDigest:
        return cls(len(payload), hashlib.sha256(payload).hexdigest(), payload[:HEAD_BYTES])

    def encode(self) -> bytes:
        digest = {"size": self.size, "sha256": self.sha256, "head": self.head}
        packed: bytes = msgpack.packb({"v": FORMAT_VERSION, "digest": digest}, use_bin_type=True)
        return packed


def decode_digest(payload: bytes) -> PayloadDigest | None:
    """The digest a payload is, or None if it is none (a command, or garbage)."""
    try:
        obj = msgpack.unpackb(payload, raw=False)
    except Exception:  # msgpack raises several unrelated types
        return None
    if not isinstance(obj, dict) or obj.get("v") != FORMAT_VERSION:
        return None
    digest = obj.get("digest")
    if not isinstance(digest, dict):
        return None
    size, sha256, head = digest.get("size"), digest.get("sha256"), digest.get("head")
    if isinstance(size, int) and isinstance(sha256, str) and isinstance(head, bytes):
        return PayloadDigest(size, sha256, head)
    return None
