"""Decoding a recording with the schema libraries alone (never staxbt's reader):
mcap-protobuf-support's decoder for the Foxglove channels, jsonschema for staxbt's JSON ones."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from jsonschema import Draft202012Validator
from mcap.decoder import DecoderFactory as McapDecoderFactory
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory as ProtobufDecoderFactory
from scipy.spatial.transform import Rotation


class JsonSchemaDecoderFactory(McapDecoderFactory):
    """Decodes a JSON channel by validating each message against the JSON Schema its file
    stores (the schema must itself be valid draft 2020-12)."""

    def decoder_for(self, message_encoding, schema):
        if message_encoding != "json" or schema is None or schema.encoding != "jsonschema":
            return None
        body = json.loads(schema.data)
        Draft202012Validator.check_schema(body)
        validator = Draft202012Validator(body)

        def decode(data: bytes) -> dict:
            message = json.loads(data)
            validator.validate(message)
            return message

        return decode


def decode_all(path: Path) -> tuple[dict[str, list], dict[str, tuple[str, str, str]]]:
    """Every message of every topic, decoded by the schema libraries; and per topic its
    (message encoding, schema encoding, schema name)."""
    messages: dict[str, list] = {}
    channels = {}
    with path.open("rb") as handle:
        reader = make_reader(handle, decoder_factories=[ProtobufDecoderFactory(),
                                                        JsonSchemaDecoderFactory()])
        for schema, channel, _, decoded in reader.iter_decoded_messages():
            messages.setdefault(channel.topic, []).append(decoded)
            channels[channel.topic] = (channel.message_encoding, schema.encoding, schema.name)
    with path.open("rb") as handle:
        count = make_reader(handle).get_summary().statistics.message_count
    assert sum(len(v) for v in messages.values()) == count  # every message, none skipped
    return messages, channels


def matrix(t) -> np.ndarray:
    """A foxglove.FrameTransform as a 4x4 pose of its child in its parent."""
    pose = np.eye(4)
    r = t.rotation
    pose[:3, :3] = Rotation.from_quat([r.x, r.y, r.z, r.w]).as_matrix()
    pose[:3, 3] = (t.translation.x, t.translation.y, t.translation.z)
    return pose


def transforms(messages: dict) -> list:
    """Every FrameTransform on /tf, in order."""
    return [t for m in messages["/tf"] for t in m.transforms]
