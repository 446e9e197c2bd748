"""``ros2 bag reindex``: make a bag whose recorder died readable by every tool again.

A recorder killed by SIGKILL, or stopped by a full disk, leaves storage files without an MCAP
summary and footer and no ``metadata.yaml``; only a streaming reader (ours with
``--allow-truncated``) can read them. Reindexing (no rclpy here):

* each storage file that ends without a footer is rewritten with every complete message it
  holds (the readable prefix, up to its last closed chunk), schemas, channels, QoS and type
  hashes as recorded, then a summary and a footer; the original is kept beside it as
  ``NAME_k.mcap.unfinalized``, so nothing is lost by the repair;
* a file with a footer is kept as it is;
* ``metadata.yaml`` is written from what the files hold (topics, counts, files, times), keeping
  the ``custom_data`` of a readable metadata.yaml or of the files' ``rosbag2`` record.

What a killed recorder loses is its open chunk: at most ``chunk_period_s`` (1 s) of messages,
or one chunk of ``chunk_size_bytes`` (1 MiB), whichever closes first.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from dataclasses import dataclass, replace
from pathlib import Path

import yaml

from acld_bag.errors import BagError, BagNotFoundError, EmptyBagError, ForeignBagError
from acld_bag.metadata import StorageFileSpan, bagfile_information
from acld_bag.reader import BagReader, describe_prefix, read_info
from acld_bag.records import METADATA_FILE, BagInfo, BagTopic, file_order
from acld_bag.writer import BagWriter
from acld_core.safe_files import replace_file

#: Suffix of a storage file kept as it was before its rewrite.
UNFINALIZED_SUFFIX = ".unfinalized"


@dataclass(frozen=True)
class ReindexReport:
    """What :func:`reindex` did.

    Attributes
    ----------
    info : BagInfo
        The reindexed bag, as ``ros2 bag info`` reads it now.
    rewritten : tuple of str
        Storage files rewritten from their readable prefix.
    problems : tuple of str
        Why each rewritten file was unreadable to other tools (its missing footer, damage).
    kept : tuple of str
        The originals kept beside the bag's files (``*.unfinalized``).
    """

    info: BagInfo
    rewritten: tuple[str, ...]
    problems: tuple[str, ...]
    kept: tuple[str, ...]

    def summary(self) -> str:
        """One line for the user."""
        info = self.info
        if not self.rewritten:
            return f"reindexed {info.path}: metadata.yaml rebuilt, {describe_prefix(info)}"
        kept = ", ".join(self.kept)
        return (
            f"reindexed {info.path}: recovered {describe_prefix(info)}; rewrote "
            f"{', '.join(self.rewritten)} (originals kept as {kept})"
        )


def _storage_files(path: Path) -> list[Path]:
    """The bag's storage files, in split order, whatever metadata.yaml says (it may be missing)."""
    if not path.is_dir():
        if path.exists():
            raise ForeignBagError(f"{path} is a file; reindex takes a bag directory")
        raise BagNotFoundError(f"no bag at {path}")
    files = sorted(path.glob("*.mcap"), key=file_order)
    if not files:
        raise EmptyBagError(f"bag directory {path} holds no .mcap file: nothing to reindex")
    return files


def _custom_data(path: Path, files: list[Path]) -> dict[str, str]:
    """custom_data of a readable metadata.yaml, else of a storage file's rosbag2 record."""
    try:
        return dict(read_info(path).custom_data)
    except BagError:
        pass
    for storage in files:
        try:
            found = read_info(storage).custom_data
        except BagError:
            continue
        if found:
            return dict(found)
    return {}


def _rewrite(storage: Path, scratch: Path) -> tuple[Path, str]:
    """Write the readable prefix of ``storage`` as a finalized MCAP file under ``scratch``.

    Returns the new file and the reason the original was unreadable."""
    reader = BagReader(storage, allow_truncated=True)
    messages = list(reader.messages())
    assert reader.info is not None
    target = scratch / storage.stem
    with BagWriter(target, chunk_period_s=60.0) as writer:
        for topic in reader.info.topics:
            writer.add_topic(
                topic.name,
                topic.type,
                topic.offered_qos_profiles,
                definition=reader.definitions.get(topic.type),
            )
        for message in messages:
            writer.write(message.topic, message.data, message.log_time_ns, message.publish_time_ns)
    (written,) = writer.storage_files
    return written, reader.info.problem


def reindex(path: str | os.PathLike) -> ReindexReport:
    """Rebuild ``metadata.yaml`` and finalized storage files of the bag directory ``path``.

    Raises
    ------
    BagError
        No bag there, no storage file, or a file that is not a ros2 MCAP file (one line).
    """
    path = Path(path)
    files = _storage_files(path)
    custom_data = _custom_data(path, files)
    rewritten: list[str] = []
    problems: list[str] = []
    kept: list[str] = []
    scratch = Path(tempfile.mkdtemp(prefix=".reindex-", dir=path))
    try:
        for storage in files:
            summary = read_info(storage)
            if summary.problem:
                new, problem = _rewrite(storage, scratch)
                original = storage.with_name(storage.name + UNFINALIZED_SUFFIX)
                if original.exists():
                    raise BagError(f"bag {path}: {original.name} exists already; move it away first")
                os.replace(storage, original)
                os.replace(new, storage)
                rewritten.append(storage.name)
                problems.append(problem)
                kept.append(original.name)
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    infos = [read_info(storage) for storage in files]
    topics: dict[str, BagTopic] = {}
    for found in infos:
        for topic in found.topics:
            earlier = topics.get(topic.name)
            count = topic.message_count + (earlier.message_count if earlier else 0)
            topics[topic.name] = replace(earlier or topic, message_count=count)
    spans = [
        StorageFileSpan(storage.name, found.start_ns, found.end_ns, found.message_count)
        for storage, found in zip(files, infos, strict=True)
    ]
    document = bagfile_information(list(topics.values()), spans, custom_data)
    replace_file(path / METADATA_FILE, yaml.safe_dump(document, sort_keys=False))
    return ReindexReport(read_info(path), tuple(rewritten), tuple(problems), tuple(kept))
