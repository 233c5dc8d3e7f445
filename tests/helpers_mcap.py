"""A recording read in the tests as another tool reads it (the mcap library and the standard
decoders, not the project's reader), and a scenario file written for a test."""

from __future__ import annotations

from pathlib import Path

from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory as ProtobufDecoders
from mcap_ros2.decoder import DecoderFactory as Ros2Decoders


def decoded(path: Path, decoders: tuple | None = None) -> dict[str, list[tuple[int, object]]]:
    """topic -> [(log time, message)] of every message, decoded by ``decoders`` (default:
    mcap-ros2-support's and mcap-protobuf-support's); a message they cannot decode raises."""
    factories = list(decoders) if decoders is not None else [Ros2Decoders(), ProtobufDecoders()]
    out: dict[str, list] = {}
    with open(path, "rb") as handle:
        reader = make_reader(handle, decoder_factories=factories)
        for _, channel, message, value in reader.iter_decoded_messages(log_time_order=False):
            out.setdefault(channel.topic, []).append((message.log_time, value))
    return out


def metadata(path: Path) -> dict[str, dict[str, str]]:
    """name -> the metadata record of that name."""
    with open(path, "rb") as handle:
        return {m.name: m.metadata for m in make_reader(handle).iter_metadata()}


def scenario(folder: Path, text: str, name: str = "s.yaml") -> Path:
    """``folder/name`` holding ``text``."""
    path = folder / name
    path.write_text(text)
    return path
