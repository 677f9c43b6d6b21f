"""The abstract archive: everything both archive kinds share.

A subclass only supplies its insertion rule and the storage that rule needs (see the abstract
hooks at the bottom of :class:`Archive`). Validation, the id index, counters, statistics,
sampling, selection, iteration and persistence live here once.

Archives are plain in-memory data structures: not thread-safe, no I/O except ``save``/``load``.
"""

from __future__ import annotations

import heapq
import os
import uuid
from abc import ABC, abstractmethod
from collections.abc import Iterable, Iterator, Mapping
from time import time as _now
from typing import Any, ClassVar, Self

import numpy as np

from . import persistence
from .clustering import kmeans
from .elite import Elite, Origin
from .stats import ArchiveStats, compute_stats
from .validation import (
    check_descriptor,
    check_elite_id,
    check_finite_float,
    check_int,
    check_origin,
)


def _check_rng(rng: Any) -> np.random.Generator:
    if not isinstance(rng, np.random.Generator):
        raise TypeError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
    return rng


class Archive(ABC):
    """Base class of :class:`GridArchive` and :class:`PriorityArchive`.

    Every elite gets an insertion sequence number; it breaks fitness ties (older first) in
    :meth:`top`, :meth:`select_clustered` and the priority archive's iteration and eviction.
    """

    #: file ``kind`` tag of the subclass, set through ``class X(Archive, kind="..."):``.
    kind: ClassVar[str]

    def __init_subclass__(cls, *, kind: str | None = None, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        if kind is not None:
            cls.kind = kind
            persistence.register_kind(kind, cls)

    def __init__(self, qd_offset: float = 0.0) -> None:
        self._qd_offset = check_finite_float(qd_offset, "qd_offset")
        self._elites: dict[str, Elite] = {}
        self._seq: dict[str, int] = {}  # elite id -> insertion sequence number
        self._num_adds = 0
        self._num_inserted = 0

    # ------------------------------------------------------------------ insertion

    def add(
        self,
        agent: Any,
        fitness: float,
        descriptor: Any = None,
        *,
        elite_id: str | None = None,
        origin: Origin = "reward",
        learner: int | None = None,
        step: int = 0,
        time: float | None = None,
    ) -> bool:
        """Offer one agent to the archive; returns True when it was inserted.

        The insertion rule is the subclass's (see its class docstring). ``agent`` is stored as
        given. ``descriptor`` is a 1-D sequence of ``D`` finite numbers (shape ``(D,)``).
        ``elite_id`` defaults to a fresh uuid4 hex and must not already be in the archive;
        ``time`` defaults to ``time.time()``.

        Raises:
            ValueError: non-finite fitness, a descriptor that is missing (grid), not 1-D
                numeric, non-finite or of the wrong length, a bad origin/learner/step/time/id,
                or an id already held. The archive (counters included) is then unchanged.
        """
        elite = self._make_elite(
            agent,
            fitness,
            descriptor,
            elite_id=elite_id,
            origin=origin,
            learner=learner,
            step=step,
            time=time,
        )
        if elite.id in self._elites:
            raise ValueError(f"elite_id {elite.id!r} is already in the archive")
        self._num_adds += 1
        seq = self._num_inserted
        inserted, evicted = self._admit(elite, seq)
        if inserted:
            self._num_inserted += 1
            self._index(elite, seq, evicted)
        return inserted

    def _index(self, elite: Elite, seq: int, evicted: str | None) -> None:
        """Record an admitted elite (and drop the one it evicted) in the id index."""
        if evicted is not None:
            del self._elites[evicted], self._seq[evicted]
        self._elites[elite.id] = elite
        self._seq[elite.id] = seq

    def _make_elite(
        self,
        agent: Any,
        fitness: Any,
        descriptor: Any,
        *,
        elite_id: Any,
        origin: Any,
        learner: Any,
        step: Any,
        time: Any,
    ) -> Elite:
        """Validate every field (ValueError) without touching the archive; returns the Elite."""
        clean_fitness = check_finite_float(fitness, "fitness")
        clean_descriptor = None if descriptor is None else check_descriptor(descriptor)
        self._check_descriptor(clean_descriptor)
        return Elite(
            agent=agent,
            fitness=clean_fitness,
            descriptor=clean_descriptor,
            id=uuid.uuid4().hex if elite_id is None else check_elite_id(elite_id),
            origin=check_origin(origin),  # type: ignore[arg-type]
            learner=None if learner is None else check_int(learner, "learner", minimum=0),
            step=check_int(step, "step", minimum=0),
            time=_now() if time is None else check_finite_float(time, "time"),
            cell=self._cell_of(clean_descriptor),
        )

    def clear(self) -> None:
        """Remove every elite and reset the counters; parameters stay as they are."""
        self._elites.clear()
        self._seq.clear()
        self._num_adds = 0
        self._num_inserted = 0
        self._clear_storage()

    # ------------------------------------------------------------------ queries

    @property
    def qd_offset(self) -> float:
        """Subtracted from each elite's fitness in the QD score."""
        return self._qd_offset

    def __len__(self) -> int:
        return len(self._elites)

    def __iter__(self) -> Iterator[Elite]:
        """Elites in the subclass's order (grid: cell order; priority: best first)."""
        return iter(self.elites())

    def __contains__(self, elite_id: object) -> bool:
        return isinstance(elite_id, str) and elite_id in self._elites

    def get(self, elite_id: str) -> Elite:
        """The elite with this id; KeyError when it is not (or no longer) in the archive."""
        try:
            return self._elites[elite_id]
        except KeyError:
            raise KeyError(f"no elite with id {elite_id!r} in the archive") from None

    def elites(self) -> list[Elite]:
        """A new list of the elites, in iteration order."""
        return [self._elites[i] for i in self._ordered_ids()]

    def stats(self) -> ArchiveStats:
        """Statistics recomputed from the elites held (O(N))."""
        return compute_stats(
            [e.fitness for e in self._elites.values()],
            slots=self._num_slots(),
            qd_offset=self._qd_offset,
            num_adds=self._num_adds,
            num_inserted=self._num_inserted,
        )

    def _rank_key(self, elite: Elite) -> tuple[float, int]:
        """Sort key: higher fitness first, then older (lower sequence number) first."""
        return (-elite.fitness, self._seq[elite.id])

    def top(self, k: int) -> list[Elite]:
        """The ``k`` best elites by fitness, descending (all when fewer); ties: older first."""
        k = check_int(k, "k", minimum=0)
        return heapq.nsmallest(k, self._elites.values(), key=self._rank_key)

    def sample(self, k: int, rng: np.random.Generator, replace: bool = True) -> list[Elite]:
        """``k`` elites drawn uniformly (with replacement unless ``replace=False``) using ``rng``.

        Raises:
            ValueError: the archive is empty, ``k < 0``, or ``replace=False`` and ``k > len``.
        """
        k = check_int(k, "k", minimum=0)
        _check_rng(rng)
        if not self._elites:
            raise ValueError("cannot sample from an empty archive")
        if not replace and k > len(self._elites):
            raise ValueError(f"cannot draw {k} distinct elites from an archive of {len(self._elites)}")
        elites = self.elites()  # iteration order is deterministic, so a seed fixes the draw
        return [elites[i] for i in rng.choice(len(elites), size=k, replace=replace)]

    def select_clustered(self, k: int, rng: np.random.Generator) -> list[Elite]:
        """Clustering-based selection (EDO-CS): the best elite of each of ``k`` clusters.

        Runs k-means (k-means++ seeding, :func:`~.clustering.kmeans`) over the raw descriptors
        ``(N, D)`` and returns the fittest elite of each cluster, best first. When ``k >= N``
        every elite is returned, best first. When duplicate descriptors leave fewer than ``k``
        non-empty clusters, the best elites not yet chosen fill the remaining places, so
        ``min(k, N)`` elites always come back. Deterministic given ``rng``'s state.

        Raises:
            ValueError: ``k < 1``, or some elite has no descriptor (checked even when
                ``k >= N`` so the error does not depend on the archive's size).
        """
        k = check_int(k, "k", minimum=1)
        _check_rng(rng)
        elites = self.elites()
        missing = [e.id for e in elites if e.descriptor is None]
        if missing:
            raise ValueError(
                f"select_clustered clusters descriptors, but {len(missing)} elite(s) have none "
                f"(first: {missing[0]!r}); add agents with a descriptor to use it"
            )
        if k >= len(elites):
            return sorted(elites, key=self._rank_key)
        labels = kmeans(np.array([e.descriptor for e in elites]), k, rng).labels
        best: dict[int, Elite] = {}
        for label, elite in zip(labels.tolist(), elites, strict=True):
            if label not in best or self._rank_key(elite) < self._rank_key(best[label]):
                best[label] = elite
        chosen = {e.id for e in best.values()}
        fill = [e for e in sorted(elites, key=self._rank_key) if e.id not in chosen][: k - len(best)]
        return sorted([*best.values(), *fill], key=self._rank_key)

    def __repr__(self) -> str:
        params = ", ".join(f"{k}={v!r}" for k, v in self.params.items())
        return f"{type(self).__name__}({params}; {len(self)} elites)"

    # ------------------------------------------------------------------ persistence

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write the whole archive (payloads included) atomically to ``path``; see
        :func:`~.persistence.save_archive`."""
        persistence.save_archive(self, path)

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> Self:
        """Load an archive file of this class's kind (ValueError for any other content)."""
        archive = persistence.load_archive(path)
        if not isinstance(archive, cls):
            raise ValueError(f"{os.fspath(path)} holds a {archive.kind!r} archive, not a {cls.__name__}")
        return archive

    def _export(self) -> tuple[dict[str, Any], dict[str, int], list[tuple[Elite, int]]]:
        """(params, counters, [(elite, sequence number)] in insertion order) for the file."""
        counters = {"num_adds": self._num_adds, "num_inserted": self._num_inserted}
        entries = sorted(((e, self._seq[e.id]) for e in self._elites.values()), key=lambda p: p[1])
        return dict(self.params), counters, entries

    @classmethod
    def _rebuild(
        cls, params: Mapping[str, Any], counters: Mapping[str, Any], records: Iterable[Mapping[str, Any]]
    ) -> Self:
        """Inverse of :meth:`_export`, re-validating everything (a file is untrusted input).

        ``records`` hold the keyword arguments of :meth:`add` plus ``cell`` and ``seq``.
        """
        try:
            archive = cls(**params)
        except TypeError as exc:  # unknown or missing parameter names
            raise ValueError(f"bad params for a {cls.kind} archive: {exc}") from None
        num_adds = check_int(counters.get("num_adds"), "counters.num_adds", minimum=0)
        num_inserted = check_int(counters.get("num_inserted"), "counters.num_inserted", minimum=0)
        if num_inserted > num_adds:
            raise ValueError(f"counters: num_inserted {num_inserted} > num_adds {num_adds}")
        seqs: set[int] = set()
        # Replaying in insertion order rebuilds the subclass's storage with its own rule; every
        # saved elite must be admitted without evicting another, or the file is inconsistent.
        for record in sorted(records, key=lambda r: check_int(r.get("seq"), "elite seq", minimum=0)):
            seq = record["seq"]
            if seq >= num_inserted or seq in seqs:
                raise ValueError(f"elite seq {seq} is duplicated or not below num_inserted {num_inserted}")
            seqs.add(seq)
            # None would mean "generate one" in add(); a file must carry the real values.
            check_elite_id(record["id"])
            check_finite_float(record["time"], "time")
            elite = archive._make_elite(
                record["agent"],
                record["fitness"],
                record["descriptor"],
                elite_id=record["id"],
                origin=record["origin"],
                learner=record["learner"],
                step=record["step"],
                time=record["time"],
            )
            if elite.cell != record["cell"]:
                raise ValueError(
                    f"elite {elite.id!r}: stored cell {record['cell']!r} != computed {elite.cell!r}"
                )
            if elite.id in archive._elites:
                raise ValueError(f"elite id {elite.id!r} appears twice")
            inserted, evicted = archive._admit(elite, seq)
            if not inserted or evicted is not None:
                raise ValueError(
                    f"elite {elite.id!r} conflicts with another saved elite (same cell or over capacity)"
                )
            archive._index(elite, seq, None)
        archive._num_adds, archive._num_inserted = num_adds, num_inserted
        return archive

    # ------------------------------------------------------------------ subclass hooks

    @property
    @abstractmethod
    def params(self) -> dict[str, Any]:
        """Constructor arguments (plain JSON/msgpack types) that rebuild an empty twin."""

    @abstractmethod
    def _num_slots(self) -> int:
        """Denominator of ``coverage``: number of cells, or capacity."""

    @abstractmethod
    def _check_descriptor(self, descriptor: tuple[float, ...] | None) -> None:
        """Raise ValueError when a (generically valid) descriptor does not suit this archive."""

    @abstractmethod
    def _cell_of(self, descriptor: tuple[float, ...] | None) -> int | None:
        """The ``Elite.cell`` value for an already checked descriptor."""

    @abstractmethod
    def _admit(self, elite: Elite, seq: int) -> tuple[bool, str | None]:
        """Apply the insertion rule to a validated elite whose id is new.

        When admitted, update the subclass storage and return ``(True, evicted_id_or_None)``;
        otherwise leave the elites held unchanged and return ``(False, None)``. The base
        updates its id index and counters.
        """

    @abstractmethod
    def _ordered_ids(self) -> list[str]:
        """Ids of the elites held, in iteration order."""

    @abstractmethod
    def _clear_storage(self) -> None:
        """Drop every elite from the subclass storage."""
