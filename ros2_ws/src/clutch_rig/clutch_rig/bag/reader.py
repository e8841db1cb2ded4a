"""Reading rig bags with the independent decoder (``mcap`` + ``mcap-ros2-support``).

:func:`iter_raw` walks the file record by record (the non-summary path), so it reads complete files
and files cut short by a crash alike: everything up to the last complete chunk is returned and the
result object says the file was truncated.
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from typing import Any

from mcap.exceptions import InvalidMagic
from mcap.records import Channel, Footer, Header, Message, Metadata, Schema, Statistics
from mcap.stream_reader import StreamReader

from ..errors import NotAnMcapFileError


@dataclass
class BagReadResult:
    """Filled in while iterating: what the walk found."""

    complete: bool = False  # footer reached
    truncated: bool = False
    error: str | None = None
    profile: str | None = None
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    statistics: Statistics | None = None
    counts: dict[str, int] = field(default_factory=dict)


def _note(res: BagReadResult, rec: object) -> None:
    """Record a non-message record (channel, schema, metadata, statistics, footer, header)."""
    if isinstance(rec, Channel):
        res.channels[rec.id] = rec
    elif isinstance(rec, Schema):
        res.schemas[rec.id] = rec
    elif isinstance(rec, Metadata):
        res.metadata[rec.name] = dict(rec.metadata)
    elif isinstance(rec, Statistics):
        res.statistics = rec
    elif isinstance(rec, Footer):
        res.complete = True
    elif isinstance(rec, Header):
        res.profile = rec.profile


def iter_raw(
    path: str | os.PathLike[str],
    topics: Iterable[str] | None = None,
    result: BagReadResult | None = None,
) -> Iterator[tuple[Schema | None, Channel, Message]]:
    """Yield ``(schema, channel, message)`` in file order, tolerating a truncated tail."""
    res = result if result is not None else BagReadResult()
    wanted = set(topics) if topics is not None else None
    with open(path, "rb") as f:
        reader = StreamReader(f, validate_crcs=True)
        try:
            for rec in reader.records:
                if not isinstance(rec, Message):
                    _note(res, rec)
                    continue
                ch = res.channels.get(rec.channel_id)
                if ch is None or (wanted is not None and ch.topic not in wanted):
                    continue
                res.counts[ch.topic] = res.counts.get(ch.topic, 0) + 1
                yield res.schemas.get(ch.schema_id), ch, rec
        except InvalidMagic as exc:
            if res.profile is None:
                raise NotAnMcapFileError(f"{path} is not an MCAP file ({exc})") from exc
            res.truncated = True
            res.error = f"{type(exc).__name__}: {exc}"
        except Exception as exc:
            if res.profile is None and not res.channels:
                raise NotAnMcapFileError(f"{path} is not a readable MCAP file ({exc})") from exc
            res.truncated = True
            res.error = f"{type(exc).__name__}: {exc}"
    if not res.complete:
        res.truncated = True


def iter_decoded(
    path: str | os.PathLike[str],
    topics: Iterable[str] | None = None,
    result: BagReadResult | None = None,
    schema_names: Iterable[str] | None = None,
) -> Iterator[tuple[Channel, Message, Any]]:
    """Yield ``(channel, message, decoded)``; decoding by mcap-ros2-support from the schema text."""
    from mcap_ros2.decoder import DecoderFactory

    factory = DecoderFactory()
    decoders: dict[int, Any] = {}
    only = set(schema_names) if schema_names is not None else None
    for schema, channel, message in iter_raw(path, topics, result):
        if schema is None:
            continue
        if only is not None and schema.name not in only:
            continue
        dec = decoders.get(schema.id)
        if dec is None:
            dec = factory.decoder_for(channel.message_encoding, schema)
            if dec is None:
                continue
            decoders[schema.id] = dec
        yield channel, message, dec(message.data)


def read_summary(path: str | os.PathLike[str]) -> Any:
    """The summary of a complete file (``None`` if the file has none)."""
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        return make_reader(f).get_summary()
