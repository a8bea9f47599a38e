"""Recovery of an unfinished or damaged rosbag2 (MCAP) recording: :func:`recover_bag`.

Part of the algorithmic core: no rclpy. ``hand-retarget bag recover`` calls it. It turns an unfinished
bag (no footer, no ``metadata.yaml``: a killed recorder) into a complete, indexed bag that ``ros2 bag
play``, rosbags and the ``mcap`` tools open: every complete, CRC-checked record is streamed out of the
damaged file (:func:`hand_retarget_ros.bags.mcap_stream.stream_records`), rewritten with an
:class:`~hand_retarget_ros.bags.crash_safe_writer.EpisodeWriter`, and ``metadata.yaml`` is rebuilt. Episode
metadata (``/episode/metadata``) is carried into ``custom_data``; when the recording never reached its
stop, the episode's metrics are recomputed from the recorded ``/object/pose`` and
``/hand_model/contact_distances`` and a final metadata message with ``"phase": "recovered"`` is appended.
"""

from __future__ import annotations

import json
import shutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml
from mcap.records import Channel, Message, Schema

from hand_retarget_ros.bags.crash_safe_writer import EpisodeWriter, RecordingError
from hand_retarget_ros.bags.mcap_stream import is_complete_mcap, stream_records
from hand_retarget_ros.bags.typestore import STRING_TYPE, TYPESTORE
from hand_retarget_ros.episodes.metadata import (
    EPISODE_METADATA_TOPIC,
    EpisodeStats,
    custom_data_from_metadata,
    episode_metadata_json,
    read_episode_metadata,
)

__all__ = ["RecoveryReport", "recover_bag"]


@dataclass
class RecoveryReport:
    """What :func:`recover_bag` did."""

    source: Path
    output: Path
    recovered: bool  # False: the bag was complete already and nothing was written
    messages: int = 0
    counts: dict[str, int] = field(default_factory=dict)
    start_ns: int | None = None
    end_ns: int | None = None
    problems: list[str] = field(default_factory=list)  # per input file: why it was incomplete
    metadata: dict[str, Any] | None = None  # the last episode metadata (after recovery)
    appended_metadata: bool = False  # a 'recovered' /episode/metadata message was added (not in messages)


def _inputs(src: Path) -> tuple[list[Path], bool]:
    """(mcap files, whether the bag is complete) of a bag directory or bare file."""
    if src.is_dir():
        mcaps = sorted(p for p in src.glob("*.mcap") if p.is_file())
        if not mcaps:
            raise RecordingError(f"{src}: no .mcap file in the directory (only MCAP bags can be recovered)")
        complete = (src / "metadata.yaml").exists() and all(is_complete_mcap(p) for p in mcaps)
        return mcaps, complete
    if src.is_file():
        return [src], is_complete_mcap(src)
    raise RecordingError(f"{src}: no such file or directory")


def recover_bag(
    path: str | Path, out: str | Path | None = None, *, force: bool = False, flush_interval_s: float = 5.0
) -> RecoveryReport:
    """Rebuild a complete rosbag2 (MCAP) bag from an unfinished or damaged recording.

    Args:
        path: a bag directory (``metadata.yaml`` may be missing) or a bare ``.mcap`` file.
        out: where to write the recovered bag (a directory; a name ending in ``.mcap`` gives a
            bare file). ``None``: in place (the storage file is replaced atomically by the
            recovered one, other ``.mcap`` files of the directory are merged into it and removed,
            ``metadata.yaml`` is (re)written).
        force: rewrite even when the bag is complete already (default: report and do nothing).

    Every complete message record is kept, in file order, with its log / publish time and
    sequence; schemas and channels (with their QoS metadata) come from the original. A partial
    trailing chunk or record (the last < ``flush_interval_s`` of a killed recording) is lost.

    Raises:
        RecordingError: no such path, no MCAP inside, nothing readable, or ``out`` exists.
    """
    src = Path(path)
    files, complete = _inputs(src)
    if complete and not force and out is None:
        return RecoveryReport(src, src, recovered=False, metadata=(read_episode_metadata(src) or [None])[-1])

    in_place = out is None
    if in_place:
        bag_dir = src if src.is_dir() else src.parent / f".{src.name}.recover"
        work = bag_dir / ".recover" if src.is_dir() else bag_dir
        if work.exists():
            shutil.rmtree(work)
        storage_name = f"{src.name}.mcap" if src.is_dir() else src.name
        final = src
    else:
        final = Path(out)
        if final.exists():
            raise RecordingError(f"{final}: already exists")
        if final.suffix == ".mcap":
            work = final.parent / f".{final.name}.recover"
            if work.exists():
                shutil.rmtree(work)
            storage_name = final.name
        else:
            work = final
            storage_name = f"{final.name}.mcap"

    writer = EpisodeWriter(
        work, flush_interval_s=flush_interval_s, storage_name=storage_name, library="hand_retarget_ros bag recover"
    )
    stats = EpisodeStats()
    last_meta: dict[str, Any] | None = None
    problems: list[str] = []
    try:
        for f in files:
            schemas: dict[int, Schema] = {}
            channels: dict[int, tuple[str, str]] = {}  # channel id -> (topic, msgtype)

            def on_record(rec: Any, schemas=schemas, channels=channels) -> None:
                nonlocal last_meta
                if isinstance(rec, Schema):
                    schemas[rec.id] = rec
                elif isinstance(rec, Channel):
                    schema = schemas.get(rec.schema_id)
                    if schema is None:
                        return
                    msgtype = schema.name
                    channels[rec.id] = (rec.topic, msgtype)
                    if not writer.has_topic(rec.topic):
                        qos: list[dict[str, Any]] = []
                        raw_qos = rec.metadata.get("offered_qos_profiles", "")
                        if raw_qos:
                            try:
                                qos = list(yaml.safe_load(raw_qos) or [])
                            except yaml.YAMLError:
                                qos = []
                        writer.add_topic(
                            rec.topic,
                            msgtype,
                            qos,
                            msgdef=(schema.data.decode("utf-8", "replace"), schema.encoding or "ros2msg"),
                            rihs01=rec.metadata.get("topic_type_hash") or None,
                            serialization_format=rec.message_encoding or "cdr",
                        )
                elif isinstance(rec, Message):
                    known = channels.get(rec.channel_id)
                    if known is None:
                        return
                    topic, msgtype = known
                    writer.write(topic, rec.data, rec.log_time, rec.publish_time, rec.sequence)
                    stats.feed(topic, msgtype, rec.data, rec.log_time)
                    if topic == EPISODE_METADATA_TOPIC and msgtype == STRING_TYPE:
                        try:
                            last_meta = json.loads(TYPESTORE.deserialize_cdr(bytes(rec.data), STRING_TYPE).data)
                        except Exception:  # noqa: BLE001 - a bad metadata message is skipped
                            pass

            problem = stream_records(f, on_record)
            if problem is not None:
                problems.append(f"{f.name}: {problem}")
        if writer.message_count == 0:
            raise RecordingError(f"{src}: no complete message could be recovered ({'; '.join(problems) or 'empty'})")
        meta = dict(last_meta) if isinstance(last_meta, dict) else {}
        recovered_count, recovered_counts = writer.message_count, writer.counts
        appended = meta.get("phase") not in ("stop", "recovered")
        if appended:
            m = stats.metrics()
            meta.update(
                {
                    "phase": "recovered",
                    "success": m["success"],
                    "metrics": m,
                    "counts": writer.counts,
                    "stop_reason": "recovered after an unclean end",
                }
            )
            writer.write_string(EPISODE_METADATA_TOPIC, episode_metadata_json(**meta), writer.end_ns or 0)
        for key, value in custom_data_from_metadata(meta).items():
            writer.set_custom_data(key, value)
        writer.close()
    except BaseException:
        writer.abort()
        shutil.rmtree(work, ignore_errors=True)
        raise

    report = RecoveryReport(
        src,
        final,
        recovered=True,
        messages=recovered_count,
        counts=recovered_counts,
        start_ns=writer.start_ns,
        end_ns=writer.end_ns,
        problems=problems,
        metadata=meta,
        appended_metadata=appended,
    )
    # put the result in place
    if in_place and src.is_dir():
        (work / storage_name).replace(src / storage_name)
        for f in files:
            if f.name != storage_name and f.exists():
                f.unlink()
        (work / "metadata.yaml").replace(src / "metadata.yaml")
        shutil.rmtree(work, ignore_errors=True)
    elif work != final:  # a bare .mcap: in place, or an output name ending in .mcap
        (work / storage_name).replace(final)
        shutil.rmtree(work, ignore_errors=True)
    return report
