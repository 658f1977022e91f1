"""swarm.protocol.digest: what a step frame carries in place of a payload too large to carry."""

from __future__ import annotations

import hashlib

import msgpack

from swarm.protocol.digest import HEAD_BYTES, PayloadDigest, decode_digest
from swarm.protocol.messages import Command


def test_a_digest_names_size_hash_and_first_bytes_and_round_trips():
    payload = bytes(range(256)) * 4096
    digest = PayloadDigest.of(payload)
    assert digest.size == len(payload)
    assert digest.sha256 == hashlib.sha256(payload).hexdigest()
    assert digest.head == payload[:HEAD_BYTES]
    encoded = digest.encode()
    assert len(encoded) < 200
    assert decode_digest(encoded) == digest


def test_anything_else_is_no_digest():
    command = Command(seq=1, step=0, t_s=0.0, phi1_dot=0.0, phi2_dot=0.0).encode()
    assert decode_digest(command) is None
    assert decode_digest(b"\xc1 garbage") is None
    assert decode_digest(msgpack.packb({"v": 2, "digest": {"size": "big"}})) is None
    assert decode_digest(msgpack.packb([1, 2])) is None
