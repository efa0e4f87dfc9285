"""A test's side of a Foxglove WebSocket connection: the subprotocol the SDK's server speaks, and
CDR payloads decoded with the project's typestore (a rosbags message class; ``Any``, as in
:mod:`ladle_twin_ros.io.bag`)."""

from functools import cache
from typing import Any

from rosbags.typesys.store import Typestore
from websockets.typing import Subprotocol

from ladle_twin_ros.io.bag import typestore

SUBPROTOCOL = Subprotocol("foxglove.sdk.v1")


@cache
def store() -> Typestore:
    """The project's typestore, built once."""
    return typestore()


def decode(raw: bytes, typename: str) -> Any:
    """The message of type ``typename`` (``pkg/msg/Name``) in CDR bytes ``raw``."""
    return store().deserialize_cdr(raw, typename)
