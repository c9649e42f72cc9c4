"""Repair the bag of a killed recorder: the ``ctr_record --reindex BAG`` part of ctr_record.

A recorder killed hard (SIGKILL, the OOM killer, a crash) leaves a bag directory without
``metadata.yaml``; its MCAP file has no summary and no footer, its sqlite3 database may have
an open transaction (a hot journal). rosbags cannot open either. :func:`reindex` reads what
reached the disk and rewrites it as a complete bag:

- MCAP (:func:`scan_mcap`): the data section is read record by record, chunks unpacked, up to
  the last complete record; a record cut by the kill and everything after it is dropped. The
  summary is never read.
- sqlite3 (:func:`scan_sqlite3`): the open transaction is rolled back first
  (:func:`roll_back_sqlite_journal`), so only committed messages are read.
- :func:`rewrite` writes the topics (names, types, message definitions, offered QoS) and the
  messages with their receive times into a new bag, in a work directory inside the bag; only
  once it is complete does it replace the storage file and add ``metadata.yaml``.

What this recovers from a killed ``ctr_record`` (every message received before its last
flush) is stated in :mod:`ctr_bringup.record`.
"""

from __future__ import annotations

import io
import os
import shutil
import sqlite3
import struct
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import BinaryIO, NamedTuple

from rosbags.interfaces import Connection, ConnectionExtRosbag2, Qos
from rosbags.rosbag2 import Reader, ReaderError, StoragePlugin, Writer
from rosbags.rosbag2.storage_mcap import decompress, get_qos
from rosbags.typesys import Stores, TypesysError, get_types_from_idl, get_types_from_msg
from rosbags.typesys import get_typestore

STORAGE_SUFFIXES = {".mcap": StoragePlugin.MCAP, ".db3": StoragePlugin.SQLITE3}
REINDEX_DIR = ".reindex"

MCAP_MAGIC = b"\x89MCAP0\r\n"
MCAP_SCHEMA, MCAP_CHANNEL, MCAP_MESSAGE, MCAP_CHUNK, MCAP_DATA_END = 0x03, 0x04, 0x05, 0x06, 0x0F


class BagRecoveryError(Exception):
    """A bag that cannot be read or repaired (not a bag, corrupt storage); one line."""


def type_hash(msgtype: str, encoding: str, msgdef: str) -> str:
    """RIHS01 type hash of a message definition as stored in a bag.

    :param msgtype: type name
    :param encoding: ``ros2msg`` or ``ros2idl``
    :param msgdef: the full definition, dependencies included (as rosbags writes it)
    :return: the hash, ``RIHS01_...``
    :raises TypesysError: the definition does not parse
    """
    typestore = get_typestore(Stores.EMPTY)
    if encoding == "ros2idl":
        typestore.register(get_types_from_idl(msgdef))
    else:
        typestore.register(get_types_from_msg(msgdef, msgtype))
    return typestore.hash_rihs01(msgtype)


class RecoveredTopic(NamedTuple):
    """A connection found in a storage file."""

    key: int
    topic: str
    msgtype: str
    msgdef: str
    digest: str
    serialization_format: str
    offered_qos_profiles: list[Qos]


class RecoveredMessage(NamedTuple):
    """A message found in a storage file."""

    key: int
    timestamp: int
    data: bytes


Recovered = RecoveredTopic | RecoveredMessage


class _Fields:
    """Reads the little-endian fields of one MCAP record body in order."""

    def __init__(self, body: bytes, offset: int = 0) -> None:
        self.body = body
        self.offset = offset

    def _unpack(self, fmt: str) -> int:
        (value,) = struct.unpack_from(fmt, self.body, self.offset)
        self.offset += struct.calcsize(fmt)
        return value

    def uint16(self) -> int:
        return self._unpack("<H")

    def uint32(self) -> int:
        return self._unpack("<I")

    def uint64(self) -> int:
        return self._unpack("<Q")

    def skip(self, length: int) -> None:
        self.offset += length

    def sized(self, length: int) -> bytes:
        data = self.body[self.offset:self.offset + length]
        self.offset += length
        return data

    def string(self) -> str:
        return self.sized(self.uint32()).decode()

    def rest(self) -> bytes:
        return self.sized(len(self.body) - self.offset)


def _records(stream: BinaryIO, size: int) -> Iterator[tuple[int, bytes]]:
    """(opcode, body) of each complete record from the stream position; stop at a cut one."""
    while True:
        header = stream.read(9)
        if len(header) < 9:
            return
        opcode, length = struct.unpack("<BQ", header)
        if stream.tell() + length > size:
            return
        yield opcode, stream.read(length)


def _chunk_content(body: bytes) -> bytes:
    fields = _Fields(body)
    fields.skip(16)  # message start and end time
    size, crc = fields.uint64(), fields.uint32()
    compression = fields.string()
    try:
        return decompress(fields.sized(fields.uint64()), compression, size, crc)
    except ReaderError as error:
        raise BagRecoveryError(f"corrupt MCAP chunk: {error}") from None


def _mcap_records(stream: BinaryIO, size: int) -> Iterator[tuple[int, bytes]]:
    """Records of the data section, chunks unpacked; stop at the data end or a cut record."""
    for opcode, body in _records(stream, size):
        if opcode == MCAP_DATA_END:
            return
        if opcode == MCAP_CHUNK:
            content = _chunk_content(body)
            yield from _records(io.BytesIO(content), len(content))
        else:
            yield opcode, body


def _mcap_topic(body: bytes, schemas: dict[int, tuple[str, str, str]]) -> RecoveredTopic:
    fields = _Fields(body)
    key, schema_id = fields.uint16(), fields.uint16()
    topic, encoding = fields.string(), fields.string()
    metadata = fields.sized(fields.uint32())
    if schema_id not in schemas:
        raise BagRecoveryError(f"MCAP channel {topic} refers to unknown schema {schema_id}")
    msgtype, schema_encoding, msgdef = schemas[schema_id]
    try:
        digest = type_hash(msgtype, schema_encoding, msgdef)
    except TypesysError as error:
        raise BagRecoveryError(f"cannot parse the definition of {msgtype}: {error}") from None
    return RecoveredTopic(key, topic, msgtype, msgdef, digest, encoding, get_qos(metadata))


def scan_mcap(path: Path) -> Iterator[Recovered]:
    """Topics and messages of an MCAP file in file order, up to its last complete record.

    The file may lack summary and footer (a killed writer); the summary is not read.

    :param path: the ``.mcap`` file
    :return: iterator of topics (before their messages) and messages
    :raises BagRecoveryError: not an MCAP file, or an inconsistent one
    """
    schemas: dict[int, tuple[str, str, str]] = {}
    with path.open("rb") as stream:
        magic = stream.read(len(MCAP_MAGIC))
        if magic != MCAP_MAGIC:
            state = "empty: nothing was flushed" if not magic else "not an MCAP file"
            raise BagRecoveryError(f"{path} is {state}")
        for opcode, body in _mcap_records(stream, path.stat().st_size):
            if opcode == MCAP_SCHEMA:
                fields = _Fields(body)
                key = fields.uint16()
                schemas[key] = (fields.string(), fields.string(), fields.sized(fields.uint32())
                                .decode())
            elif opcode == MCAP_CHANNEL:
                yield _mcap_topic(body, schemas)
            elif opcode == MCAP_MESSAGE:
                fields = _Fields(body)
                key = fields.uint16()
                fields.skip(4)  # sequence
                timestamp = fields.uint64()  # log time
                fields.skip(8)  # publish time
                yield RecoveredMessage(key, timestamp, fields.rest())


def roll_back_sqlite_journal(path: Path) -> None:
    """Roll back the transaction a killed writer left open, as any read-write open does.

    rosbags reads databases with ``immutable=1``, which ignores a hot journal and could see
    pages of the uncommitted transaction.

    :param path: the ``.db3`` file
    """
    connection = sqlite3.connect(path)
    try:
        connection.execute("SELECT count(*) FROM sqlite_master").fetchone()
    except sqlite3.DatabaseError as error:
        raise BagRecoveryError(f"{path} is not a readable sqlite3 database: {error}") from None
    finally:
        connection.close()


def scan_sqlite3(path: Path) -> Iterator[Recovered]:
    """Topics, then messages (by time), of the committed part of a rosbag2 sqlite3 database.

    :param path: the ``.db3`` file
    :return: iterator of topics and messages
    :raises BagRecoveryError: not a rosbag2 database
    """
    roll_back_sqlite_journal(path)
    try:
        with Reader(path) as reader:
            for connection in reader.connections:
                ext = connection.ext
                if not isinstance(ext, ConnectionExtRosbag2):
                    continue
                yield RecoveredTopic(connection.id, connection.topic, connection.msgtype,
                                     connection.msgdef.data, connection.digest,
                                     ext.serialization_format, ext.offered_qos_profiles)
            for connection, timestamp, data in reader.messages():
                yield RecoveredMessage(connection.id, timestamp, data)
    except ReaderError as error:
        raise BagRecoveryError(f"cannot read {path}: {error}") from None


def rewrite(records: Iterable[Recovered], path: Path, plugin: StoragePlugin) -> dict[str, int]:
    """Write recovered topics and messages into a new, complete bag.

    :param records: topics and messages; a topic comes before its messages
    :param path: the new bag's directory (must not exist)
    :param plugin: storage of the new bag
    :return: messages per topic
    """
    connections: dict[int, Connection] = {}
    counts: dict[str, int] = {}
    with Writer(path, version=9, storage_plugin=plugin) as writer:
        for record in records:
            if isinstance(record, RecoveredTopic):
                if record.key not in connections:
                    connections[record.key] = writer.add_connection(
                        record.topic, record.msgtype, msgdef=record.msgdef,
                        rihs01=record.digest, serialization_format=record.serialization_format,
                        offered_qos_profiles=record.offered_qos_profiles)
                    counts.setdefault(record.topic, 0)
            elif record.key in connections:
                connection = connections[record.key]
                writer.write(connection, record.timestamp, record.data)
                counts[connection.topic] += 1
    return counts


def find_storage_file(bag: Path) -> Path:
    """The single storage file (``.mcap`` or ``.db3``) of a bag directory.

    :param bag: bag directory
    :return: path of the storage file
    :raises BagRecoveryError: not a directory, or not exactly one storage file
    """
    if not bag.is_dir():
        raise BagRecoveryError(f"{bag} is not a bag directory")
    files = sorted(path for path in bag.iterdir()
                   if path.suffix in STORAGE_SUFFIXES and path.is_file())
    if len(files) != 1:
        raise BagRecoveryError(f"expected one .mcap or .db3 file in {bag}, found {len(files)}")
    return files[0]


def reindex(bag: Path) -> dict[str, int]:
    """Make a bag whose recorder was killed readable: rewrite its storage file, add metadata.

    The original file is replaced only once the new one is complete.

    :param bag: bag directory without ``metadata.yaml``
    :return: messages per topic in the repaired bag
    :raises BagRecoveryError: the bag cannot be read
    """
    storage_file = find_storage_file(bag)
    plugin = STORAGE_SUFFIXES[storage_file.suffix]
    work = bag / REINDEX_DIR
    if work.exists():
        shutil.rmtree(work)  # left by an interrupted reindex
    scan = scan_mcap if plugin is StoragePlugin.MCAP else scan_sqlite3
    new_bag = work / storage_file.stem
    try:
        counts = rewrite(scan(storage_file), new_bag, plugin)
        journal = storage_file.with_name(f"{storage_file.name}-journal")
        journal.unlink(missing_ok=True)  # rolled back already; must not touch the new file
        os.replace(new_bag / storage_file.name, storage_file)
        os.replace(new_bag / "metadata.yaml", bag / "metadata.yaml")
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return counts
