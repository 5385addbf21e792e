"""Read a run back from its MCAP file, knowing only the message contract (SPEC §7).

Messages are read by the nodes' own codec (bag/cdr.py) on channels whose schema names the
contract's types (Float64MultiArray, and DiagnosticArray for /diagnostics), checked against the
contract and assembled into the core's Trajectory; a message that breaks the contract is
counted and skipped, as the live nodes drop it. Messages are grouped by the run identity they
carry (contract.require_run): the bag is scored on its run's (`choose_run`), the others are
counted as foreign and skipped, as the run's own nodes ignored them.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path
import struct
from typing import Any, Iterator

from mcap.exceptions import EndOfFile, InvalidMagic, McapError
from mcap.records import Channel, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
import numpy as np

from greenhouse_ros.bag import cdr, contract, rosbag2
from greenhouse_ros.bag.contract import Sample, Topic
from greenhouse_ros.closed_loop import Trajectory
from greenhouse_ros.diagnostics import Level, NodeHealth
from greenhouse_ros.errors import ContractError, GreenhouseError


class BagFormatError(GreenhouseError, ValueError):
    """A file is not an MCAP bag of this contract, or it was cut short."""


class BagConflictError(BagFormatError):
    """Two messages of one topic and step of the run say different things (a sender that
    names the run's identity, or a node that changed its mind; another run's messages are
    foreign, not conflicts): which one is the run is not the reader's call."""


class BagRunError(BagConflictError):
    """A bag holds messages of several runs and nothing says which one it is the record of."""


ON_CONFLICT = ('refuse', 'first')
"""What read_bag does with conflicting messages: refuse the bag (the default), or keep the first
message of each topic and step, as the live nodes act on the first."""


@dataclass
class TrajectoryAssembler:
    """Collects decoded samples by topic and step, and builds the Trajectory they describe."""

    samples: dict[str, dict[int, Sample]] = field(default_factory=dict)
    rejected: int = 0
    duplicates: int = 0
    """Messages repeating an earlier one of their topic and step to the bit (a node saying a
    step again): harmless, counted."""
    conflicts: int = 0
    """Messages that differ from the first of their topic and step: two senders disagree about
    the run, and the first is kept only provisionally (read_bag)."""
    first_conflicts: list[tuple[str, int]] = field(default_factory=list)
    """(topic, step) of the first few conflicts, to name them."""

    def add(self, topic: Topic, sample: Sample) -> None:
        per_step = self.samples.setdefault(topic.name, {})
        first = per_step.get(sample.step)
        if first is None:
            per_step[sample.step] = sample
        elif np.array_equal(first.values, sample.values, equal_nan=True):
            self.duplicates += 1
        else:
            self.conflicts += 1
            if len(self.first_conflicts) < 5:
                self.first_conflicts.append((topic.name, sample.step))

    @property
    def messages(self) -> int:
        """Samples kept (the first of each topic and step)."""
        return sum(len(per_step) for per_step in self.samples.values())

    def missing(self, m: int) -> list[str]:
        """The topics row m still lacks: its measurement and weather, the control applied over
        [m-1, m) and, in a bag that records the state at all, its state (a run stopped by
        SIGINT can end between a step's messages)."""
        needed = [(contract.MEASUREMENT, m), (contract.WEATHER, m)]
        if m > 0:
            needed.append((contract.APPLIED_CONTROL, m - 1))
        if self.samples.get(contract.STATE.name):
            needed.append((contract.STATE, m))
        return [topic.name for topic, step in needed
                if step not in self.samples.get(topic.name, {})]

    def complete(self, m: int) -> bool:
        """Row m is complete: it lacks nothing (missing)."""
        return not self.missing(m)

    def row(self, m: int) -> tuple[Any, Any, Any] | None:
        """Row m as (d(m), y(m), u(m-1) or None for m = 0); None while it is incomplete."""
        if not self.complete(m):
            return None
        u = self.samples[contract.APPLIED_CONTROL.name][m - 1] if m > 0 else None
        return (self.samples[contract.WEATHER.name][m].values,
                self.samples[contract.MEASUREMENT.name][m].values,
                u.values if u is not None else None)

    def forget_before(self, step: int) -> None:
        """Drop every sample of a step before `step` (a consumer that needs only the rows
        still to come keeps its memory flat over a season)."""
        for topic, per_step in self.samples.items():
            if per_step and min(per_step) < step:
                self.samples[topic] = {k: v for k, v in per_step.items() if k >= step}

    def last_complete_step(self) -> int:
        """The largest M such that rows 0..M are complete (complete())."""
        m = -1
        while self.complete(m + 1):
            m += 1
        return m

    def trajectory(self, *, controller: str = '', scenario: str = '',
                   start: datetime | None = None, step_s: float = 900.0) -> Trajectory:
        """Rows 0..M of the run (M = last_complete_step()).

        Raises:
            ContractError: not even step 0 was recorded.
        """
        m = self.last_complete_step()
        if m < 0:
            raise ContractError(f'no complete step: step 0 has no {", ".join(self.missing(0))}')
        rows = m + 1

        def table(topic: Topic, width: int, n: int) -> np.ndarray:
            per_step = self.samples.get(topic.name, {})
            out = np.full((rows, width), np.nan)
            for k in range(n):
                if k in per_step:
                    out[k] = per_step[k].values
            return out

        status = table(contract.CONTROLLER_STATUS, len(contract.STATUS_FIELDS), m)
        ok = np.ones(rows, dtype=bool)
        ok[:m] = np.nan_to_num(status[:m, 2], nan=1.0) > 0.5
        return Trajectory(
            d=table(contract.WEATHER, 4, rows), u=table(contract.APPLIED_CONTROL, 3, m),
            x=table(contract.STATE, 4, rows), y=table(contract.MEASUREMENT, 4, rows),
            solve_time_s=status[:, 0], iterations=np.nan_to_num(status[:, 1]).astype(np.int64),
            status=[''] * rows, ok=ok, clamped=[''] * rows, controller=controller,
            scenario=scenario, start=start, step_s=step_s,
            meta={'rejected_messages': self.rejected, 'duplicate_messages': self.duplicates,
                  'conflicting_messages': self.conflicts, 'foreign_messages': 0, 'run_id': ''})


@dataclass
class Bag:
    """What a bag holds: its trajectory, its metadata, and message counts per topic."""

    path: Path
    trajectory: Trajectory
    metadata: dict[str, str]
    counts: dict[str, int]
    truncated: bool
    health: dict[str, NodeHealth] = field(default_factory=dict)
    """Per node, what its /diagnostics said (the first status of a name and step counts)."""

    def health_line(self) -> str:
        """'nmpc_controller WARN (12 of 96 steps WARN, first: ...), plant_sim OK' or ''."""
        parts = []
        for node, h in sorted(self.health.items()):
            total = sum(h.counts.values())
            worse = (f' ({h.counts[h.worst.name]} of {total} steps {h.worst.name}, first: '
                     f'{h.first_worst})' if h.worst > Level.OK else '')
            parts.append(f'{node} {h.worst.name}{worse}')
        return ', '.join(parts)


def _records(path: Path, allow_truncated: bool) -> Iterator[Any]:
    with path.open('rb') as stream:
        reader = StreamReader(stream, skip_magic=False)
        started = False
        try:
            for record in reader.records:
                started = True
                yield record
        except (InvalidMagic, EndOfFile, McapError, ValueError, struct.error) as error:
            if not started or isinstance(error, InvalidMagic):
                raise BagFormatError(f'{path}: not an MCAP file') from None
            if not allow_truncated:
                raise BagFormatError(
                    f'{path}: truncated or corrupt ({type(error).__name__}): the recording '
                    'was not finalised; --allow-truncated scores what it holds') from None
            yield _TRUNCATED


_TRUNCATED = object()


def bag_file(path: Path) -> Path:
    """The MCAP file of `path`: the file itself, or the one file a rosbag2 bag folder's
    metadata.yaml lists (a bag split into several files is refused: runs are one file)."""
    if path.is_dir():
        files = rosbag2.described_files(path)
        if not files:
            raise FileNotFoundError(f'bag not found: {path} is a folder without '
                                    f'{rosbag2.METADATA_FILE}')
        if len(files) > 1:
            raise BagFormatError(f'{path}: a rosbag2 bag of {len(files)} files '
                                 f'({", ".join(files)}); give one MCAP file')
        path = path / files[0]
    if not path.is_file():
        raise FileNotFoundError(f'bag not found: {path}')
    return path


def choose_run(path: Path, metadata: dict[str, str], runs: dict[str, int],
               run: str | None = None) -> str:
    """The run a bag is the record of, among `runs` (identity: messages): `run` if given,
    else the one its recorder wrote in the metadata (`run_id`), else the only one it holds.

    Raises:
        BagRunError: the given run is not in the bag, or a bag without a recorded run holds
            messages of several.
    """
    def listing() -> str:
        return ', '.join(f'{r or "(none)"}: {n}' for r, n in sorted(runs.items()))
    if run is not None:
        if run not in runs:
            raise BagRunError(f'{path}: no messages of run {run or "(none)"!r} (runs and their '
                              f'messages: {listing() or "none"})')
        return run
    if 'run_id' in metadata:
        return metadata['run_id']
    if len(runs) > 1:
        raise BagRunError(f'{path}: messages of {len(runs)} runs ({listing()}) and no run '
                          'recorded in its metadata: --run ID says which one to score')
    return next(iter(runs), '')


def read_bag(path: str | Path, *, allow_truncated: bool = False,
             on_conflict: str = 'refuse', run: str | None = None) -> Bag:
    """Read and assemble a bag of this contract: an MCAP file or a rosbag2 folder of one.

    The trajectory is of one run (`choose_run`: `run`, else the recorder's, else the only
    one); messages of other runs are counted in its meta as `foreign_messages`.

    Raises:
        FileNotFoundError: no such file.
        BagFormatError: not MCAP, not the ROS 2 profile of this contract, or cut short
            (unless allow_truncated, which keeps every complete record).
        BagConflictError: two messages of one topic and step of the run differ (unless
            on_conflict is 'first': the first counts, and the conflicts are counted in the
            trajectory's meta).
        BagRunError: no run to score can be chosen (choose_run).
    """
    if on_conflict not in ON_CONFLICT:
        raise ValueError(f'on_conflict={on_conflict!r}: expected one of {ON_CONFLICT}')
    path = bag_file(Path(path))
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    decoders: dict[int, Any] = {}
    metadata: dict[str, str] = {}
    counts: dict[str, int] = {}
    assemblers: dict[str, TrajectoryAssembler] = {}   # by run identity
    rejected = 0
    readers = {t.name: cdr.TopicReader(t) for t in contract.TOPICS}
    health: dict[str, dict[str, NodeHealth]] = {}      # by run identity, then node
    seen_statuses: set[tuple[str, str, int]] = set()
    truncated = False
    for record in _records(path, allow_truncated):
        if record is _TRUNCATED:
            truncated = True
        elif isinstance(record, Schema):
            schemas[record.id] = record
        elif isinstance(record, Channel):
            channels[record.id] = record
        elif isinstance(record, Metadata) and record.name == 'greenhouse_ros':
            metadata.update(record.metadata)
        elif isinstance(record, Message):
            channel = channels.get(record.channel_id)
            if channel is None:
                raise BagFormatError(f'{path}: message on unknown channel {record.channel_id}')
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            expected = (contract.DIAGNOSTIC_ARRAY if channel.topic == contract.DIAGNOSTICS_TOPIC
                        else contract.FLOAT64_MULTI_ARRAY if channel.topic in contract.BY_NAME
                        else None)
            if expected is None:
                continue
            decoder: Any = decoders.get(channel.id)   # bytes -> Sample, or statuses
            if decoder is None:
                schema = schemas.get(channel.schema_id)
                if schema is None or schema.name != expected:
                    raise BagFormatError(f'{path}: {channel.topic} has schema '
                                         f'{getattr(schema, "name", None)!r}, expected '
                                         f'{expected}')
                # The contract's topics are read by the nodes' own reader (bag/cdr.py), so the
                # scorer takes or refuses a message's bytes exactly as the recorder did.
                decoder = decoders[channel.id] = (
                    None if channel.message_encoding != 'cdr'
                    else readers[channel.topic].read if expected == contract.FLOAT64_MULTI_ARRAY
                    else cdr.decode_diagnostic_array)
                if decoder is None:
                    raise BagFormatError(f'{path}: cannot decode {channel.message_encoding!r} '
                                         f'with {schema.encoding!r} schemas')
            if expected == contract.FLOAT64_MULTI_ARRAY:
                try:
                    sample = decoder(record.data)
                except ContractError:
                    rejected += 1
                    continue
                assemblers.setdefault(sample.run_id, TrajectoryAssembler()).add(
                    contract.BY_NAME[channel.topic], sample)
                continue
            try:
                statuses = decoder(record.data)
            except ContractError:   # a broken CDR payload is a rejected message
                rejected += 1
                continue
            rejected += _add_health(health, seen_statuses, statuses, record.log_time)
    if not any(t.name in counts for t in contract.TOPICS):
        raise BagFormatError(f'{path}: holds none of the greenhouse topics '
                             f'({", ".join(sorted(counts)) or "no messages"})')
    run_id = choose_run(path, metadata, {r: a.messages for r, a in assemblers.items()}, run)
    assembler = assemblers.get(run_id, TrajectoryAssembler())
    assembler.rejected += rejected
    foreign = sum(a.messages + a.duplicates + a.conflicts
                  for r, a in assemblers.items() if r != run_id)
    if assembler.conflicts and on_conflict == 'refuse':
        shown = ', '.join(f'{topic} step {step}' for topic, step in assembler.first_conflicts)
        more = assembler.conflicts - len(assembler.first_conflicts)
        raise BagConflictError(
            f'{path}: {assembler.conflicts} messages differ from the first of their topic '
            f'and step ({shown}{f", and {more} more" if more > 0 else ""}): two senders '
            "disagree about the run; --on-conflict first keeps each step's first message")
    start = metadata.get('start')
    try:
        trajectory = assembler.trajectory(
            controller=metadata.get('controller', ''), scenario=metadata.get('scenario', ''),
            start=datetime.fromisoformat(start) if start else None,
            step_s=float(metadata.get('step_s', 900.0)))
    except ContractError as error:
        others = f' (messages of other runs: {foreign})' if foreign else ''
        raise BagFormatError(f'{path}: run {run_id or "(none)"}: {error}{others}') from None
    trajectory.meta.update(foreign_messages=foreign, run_id=run_id)
    return Bag(path, trajectory, metadata, counts, truncated, health.get(run_id, {}))


def _add_health(health: dict[str, dict[str, NodeHealth]], seen: set[tuple[str, str, int]],
                statuses: list[cdr.Status], log_time_ns: int) -> int:
    """Count a DiagnosticArray's statuses per run (its `run_id` value, '' if none) and node; a
    status said again for the same step (a node answering a repeated step) counts once, as
    the first message of a step does. Returns how many statuses were rejected (a level that
    is none of diagnostic_msgs')."""
    rejected = 0
    for raw_level, name, message, _, values in statuses:
        run_id = next((value for key, value in values if key == contract.RUN_ID_KEY), '')
        key = (run_id, name, log_time_ns)
        if key in seen:
            continue
        seen.add(key)
        try:
            level = Level(raw_level)
        except ValueError:
            rejected += 1
            continue
        node = name.split(':', 1)[0]
        health.setdefault(run_id, {}).setdefault(node, NodeHealth()).add(level, message)
    return rejected
