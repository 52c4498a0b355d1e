"""A robot's behavior map in step with the shared map in PostGIS, without the control loop ever waiting.

:class:`SharedMap` binds one :class:`~kgcop.runtime.behavior_map.BehaviorMap` (one robot, one control loop)
to the database. Two background threads do all the database work, each on its own connection:

* :class:`AsyncWriter` — the robot's own displaceable SAs (its footprint; the humans it detects) are
  handed over by :meth:`SharedMap.publish` after each tick: a non-blocking ``put`` into a bounded queue
  (``queue_size`` batches). The thread takes everything queued, keeps the latest state per SA, and writes
  it in one transaction (one ``INSERT ... ON CONFLICT`` over ``unnest`` arrays, one ``DELETE``). When the
  queue is full (the database is slow or down) the batch is kept and merged into the next one: the tick
  never blocks, and only intermediate poses are lost, never the latest. Write errors are counted and the
  thread reconnects with a back-off.
* :class:`ChangeListener` — ``LISTEN kgcop_changes``; on each notification (ids of the rows a statement
  changed, :mod:`kgcop.store.schema`) it drains what else is pending, fetches the changed rows in one
  query per table, decodes the geometry and leaves the result in a mailbox keyed by row (latest state
  wins, so the mailbox never holds more entries than the map has rows). Notifications caused by this
  robot's own writes (``kgcop.origin``) are skipped.

:meth:`SharedMap.poll` runs between ticks in the control loop's thread: it swaps the mailbox out (a lock
held for a dict swap) and applies the changes to the behavior map — other robots' footprints as
``kg:OtherRobot`` SAs (so that ``Contains(Lane, Robot)`` keeps meaning the robot's own lane), their humans
as ``kg:Human``, injected BAs as injected BAs with their remaining lifetime, changes to the static map as
changes of the static map (the behavior map then regenerates, its static FSQs in PostGIS through
:class:`~kgcop.store.evaluator.PostGISEvaluator`). Applying takes microseconds per change and touches no
socket.

What the fleet shares (``share``): by default the robot class and the human class. Laser points are not
shared: another robot's laser sees this robot's body, and would fence it in.

Stale rows: a robot that stops (:meth:`SharedMap.close`, also run at interpreter exit) deletes its rows; a
robot that is killed leaves its last footprint, which the others keep avoiding until it is removed
(``kgcop map`` has no command for that yet: ``DELETE FROM kgcop.sa WHERE owner = 'r1'``) or a robot of the
same id starts (:meth:`SharedMap.start` deletes them first).
"""
from __future__ import annotations

import json
import queue
import statistics
import threading
import time
import weakref
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any, Self

import shapely

from kgcop.errors import KgcopError
from kgcop.runtime.compiled import KG
from kgcop.runtime.spatial import SA
from kgcop.store.db import connect, is_db_error, redact, scrub
from kgcop.store.evaluator import PostGISEvaluator
from kgcop.store.postgis import PostGISMap, annotations_to_json
from kgcop.store.schema import CHANNEL

__all__ = ["AsyncWriter", "ChangeListener", "SharedMap", "SharedStats"]

#: the classes whose SAs a robot publishes by default (its footprint, the people it detects)
DEFAULT_SHARE = (KG + "Robot", KG + "Human")
#: prefix of the ids of BAs injected through the database in a robot's behavior map
INJECTED_PREFIX = "store/"


def _percentiles(values: Sequence[float]) -> dict[str, float] | None:
    if not values:
        return None
    v = sorted(values)
    return {"n": len(v), "median": statistics.median(v), "p95": v[min(len(v) - 1, int(0.95 * len(v)))],
            "max": v[-1]}


# ------------------------------------------------------------------------------------------------- writer
class AsyncWriter:
    """The background writer of one robot's displaceable SAs (see the module docstring)."""

    def __init__(self, url: str, *, origin: str, queue_size: int = 64, purpose: str = "kgcop-writer"):
        self.db = PostGISMap(url, purpose=purpose, origin=origin)
        self._queue: queue.Queue[tuple[float, dict[str, tuple[Any, ...]], set[str]] | None] = \
            queue.Queue(maxsize=max(1, queue_size))
        self._held: tuple[float, dict[str, tuple[Any, ...]], set[str]] | None = None
        self._stop = threading.Event()
        self._idle = threading.Event()
        self._idle.set()
        #: the last write failed (the database is away): flush() does not wait for it
        self.failing = False
        self.stats: dict[str, Any] = {"submitted": 0, "held_back": 0, "transactions": 0, "rows": 0,
                                      "errors": 0, "last_error": None}
        #: seconds from submit to commit, per transaction (the oldest submit merged into it)
        self.latencies: list[float] = []
        self._thread = threading.Thread(target=self._run, name=f"kgcop-writer-{origin}", daemon=True)

    def start(self) -> None:
        self._thread.start()

    def submit(self, upserts: dict[str, tuple[Any, ...]], deletes: Iterable[str] = ()) -> bool:
        """Hand over rows (never blocks). Returns False when the queue was full: the rows are then held and
        merged into the next submit."""
        batch = (time.perf_counter(), dict(upserts), set(deletes))
        if self._held is not None:
            batch = _merge(self._held, batch)
            self._held = None
        self.stats["submitted"] += 1
        self._idle.clear()
        try:
            self._queue.put_nowait(batch)
            return True
        except queue.Full:
            self._held = batch
            self.stats["held_back"] += 1
            return False

    def flush(self, timeout: float = 5.0) -> bool:
        """Wait (off the control loop: at shutdown, in tests) until everything submitted is written; False
        at once while the database is away."""
        if self._held is not None:
            held, self._held = self._held, None
            deadline = time.monotonic() + timeout
            while True:
                try:
                    self._queue.put(held, timeout=0.05)
                    break
                except queue.Full:
                    if time.monotonic() > deadline:
                        return False
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and not self.failing:
            if self._queue.empty() and self._idle.wait(0.01) and self._queue.empty():
                return True
        return False

    def stop(self, timeout: float = 5.0) -> None:
        self.flush(timeout)
        self._stop.set()
        try:
            self._queue.put_nowait(None)
        except queue.Full:
            pass
        if self._thread.is_alive():
            self._thread.join(timeout)
        self.db.close()

    def _run(self) -> None:
        backoff = 0.05
        pending: tuple[float, dict[str, tuple[Any, ...]], set[str]] | None = None
        while True:
            if pending is None:
                self._idle.set()
                try:
                    item = self._queue.get(timeout=0.25)
                except queue.Empty:
                    if self._stop.is_set():
                        return
                    continue
                if item is None:
                    return
                self._idle.clear()
                pending = item
            while True:   # take everything queued meanwhile: latest state per SA wins
                try:
                    item = self._queue.get_nowait()
                except queue.Empty:
                    break
                if item is None:
                    self._stop.set()
                    break
                pending = _merge(pending, item)
            t0, up, dels = pending
            try:
                self.db.write_displaceable(list(up.values()), sorted(dels))
            except Exception as exc:
                if not (is_db_error(exc) or isinstance(exc, KgcopError)):
                    raise
                self.stats["errors"] += 1
                self.stats["last_error"] = scrub(getattr(exc, "problem", exc), self.db.url)
                self.failing = True
                self.db.close()
                if self._stop.is_set():
                    return
                self._stop.wait(backoff)
                backoff = min(2.0, backoff * 2)
                continue          # keep the batch: it is the latest state
            backoff = 0.05
            self.failing = False
            self.stats["transactions"] += 1
            self.stats["rows"] += len(up) + len(dels)
            self.latencies.append(time.perf_counter() - t0)
            if len(self.latencies) > 100_000:
                del self.latencies[:50_000]
            pending = None
            if self._stop.is_set() and self._queue.empty():
                self._idle.set()
                return


def _merge(a: tuple[float, dict[str, tuple[Any, ...]], set[str]],
           b: tuple[float, dict[str, tuple[Any, ...]], set[str]]) -> tuple[float, dict[str, tuple[Any, ...]], set[str]]:
    """Batch ``b`` applied on top of batch ``a`` (keeps ``a``'s submit time)."""
    up = {k: v for k, v in a[1].items() if k not in b[2]}
    up.update(b[1])
    dels = (a[2] - set(b[1])) | b[2]
    return (a[0], up, dels)


# ----------------------------------------------------------------------------------------------- listener
@dataclass
class _Change:
    table: str                       # "sa" | "ba"
    id: str
    row: Any                         # SA / StoredBA, or None: deleted
    sent: float | None = None        # perf_counter when the notification arrived
    fetched: float = 0.0             # perf_counter when the row was fetched
    fetched_wall: float = 0.0        # time.time() then


@dataclass
class _Snapshot:
    table: str
    ids: frozenset[str]
    fetched: float = 0.0


class ChangeListener:
    """LISTEN thread of one robot: fetches what others changed into a mailbox (see the module docstring)."""

    def __init__(self, url: str, *, origin: str | None, known_classes: Any, min_interval: float = 0.0,
                 purpose: str = "kgcop-listener"):
        self.url = url
        self.origin = origin
        self.known_classes = known_classes
        self.min_interval = min_interval
        self.purpose = purpose
        self._lock = threading.Lock()
        self._mail: dict[tuple[str, str], _Change] = {}
        self._snapshots: dict[str, _Snapshot] = {}
        self._stop = threading.Event()
        self.ready = threading.Event()
        self.stats: dict[str, Any] = {"notifications": 0, "own_skipped": 0, "fetches": 0, "rows_fetched": 0,
                                      "reloads": 0, "errors": 0, "last_error": None}
        self._thread = threading.Thread(target=self._run, name=f"kgcop-listener-{origin}", daemon=True)
        self._db: PostGISMap | None = None

    def start(self, timeout: float = 10.0) -> None:
        """Start the thread and wait until it listens (so that no change after this call is missed)."""
        self._thread.start()
        if not self.ready.wait(timeout):
            raise TimeoutError("the change listener did not start")
        err = self.stats.get("start_error")
        if err is not None:
            raise err

    def stop(self, timeout: float = 5.0) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout)

    def take(self) -> tuple[list[_Snapshot], list[_Change]]:
        """Everything fetched since the last call (non-blocking: a dict swap under a lock)."""
        with self._lock:
            if not self._mail and not self._snapshots:
                return [], []
            mail, self._mail = self._mail, {}
            snaps, self._snapshots = self._snapshots, {}
        return list(snaps.values()), list(mail.values())

    def _put(self, changes: Iterable[_Change], snapshot: _Snapshot | None = None) -> None:
        with self._lock:
            if snapshot is not None:
                self._snapshots[snapshot.table] = snapshot
                for key in [k for k in self._mail if k[0] == snapshot.table]:
                    del self._mail[key]
            for c in changes:
                self._mail[(c.table, c.id)] = c

    def _run(self) -> None:
        backoff = 0.1
        first = True
        while not self._stop.is_set():
            try:
                conn = connect(self.url, purpose=self.purpose)
                conn.execute(f"listen {CHANNEL}")
                self._db = PostGISMap(self.url, purpose=self.purpose)
                self._db._conn = conn     # fetch on the listening connection (notifications are buffered)
                if not first:
                    self._reload("sa")    # changes may have been missed while disconnected
                    self._reload("ba")
                first = False
                self.ready.set()
                backoff = 0.1
                self._listen(conn)
            except Exception as exc:
                if not (is_db_error(exc) or isinstance(exc, KgcopError)):
                    self.stats["start_error"] = exc
                    self.ready.set()
                    raise
                self.stats["errors"] += 1
                self.stats["last_error"] = scrub(getattr(exc, "problem", exc), self.url)
                if first:
                    self.stats["start_error"] = exc
                    self.ready.set()
                    return
                if self._db is not None:
                    self._db.close()
                self._stop.wait(backoff)
                backoff = min(2.0, backoff * 2)
        if self._db is not None:
            self._db.close()

    def _listen(self, conn: Any) -> None:
        while not self._stop.is_set():
            batch = list(conn.notifies(timeout=0.25, stop_after=1))
            if not batch:
                continue
            arrived = time.perf_counter()
            if self.min_interval > 0:
                self._stop.wait(self.min_interval)
            batch += list(conn.notifies(timeout=0))
            self._handle(batch, arrived)

    def _handle(self, batch: list[Any], arrived: float) -> None:
        want: dict[str, set[str]] = {"sa": set(), "ba": set()}
        reload: set[str] = set()
        for n in batch:
            self.stats["notifications"] += 1
            try:
                msg = json.loads(n.payload)
            except ValueError:
                continue
            table = msg.get("t")
            if table not in want:
                continue
            if self.origin is not None and msg.get("o") == self.origin:
                self.stats["own_skipped"] += 1
                continue
            ids = msg.get("ids")
            if ids is None:
                reload.add(table)
            else:
                want[table].update(str(i) for i in ids)
        for table in sorted(reload):
            self._reload(table, arrived)
        for table, ids in want.items():
            if ids and table not in reload:
                self._fetch(table, sorted(ids), arrived)

    def _fetch(self, table: str, ids: list[str], arrived: float | None) -> None:
        db = self._db
        assert db is not None
        self.stats["fetches"] += 1
        if table == "sa":
            rows = db.execute("select id, classes, annotations, displaceable, ST_AsBinary(geom), owner "
                              "from kgcop.sa where id = any(%s)", (ids,)).fetchall()
            found = self._sas(rows)
        else:
            found = {b.id: b for b in db.load_bas(ids)}
        now, wall = time.perf_counter(), time.time()
        self.stats["rows_fetched"] += len(found)
        self._put(_Change(table, i, found.get(i), arrived, now, wall) for i in ids)

    def _reload(self, table: str, arrived: float | None = None) -> None:
        db = self._db
        assert db is not None
        self.stats["reloads"] += 1
        if table == "sa":
            rows = db.execute("select id, classes, annotations, displaceable, ST_AsBinary(geom), owner "
                              "from kgcop.sa").fetchall()
            found = self._sas(rows)
        else:
            found = {b.id: b for b in db.load_bas()}
        now, wall = time.perf_counter(), time.time()
        self.stats["rows_fetched"] += len(found)
        self._put((_Change(table, i, row, arrived, now, wall) for i, row in found.items()),
                  _Snapshot(table, frozenset(found), now))

    def _sas(self, rows: list[Any]) -> dict[str, tuple[SA, str | None]]:
        db = self._db
        assert db is not None
        out: dict[str, tuple[SA, str | None]] = {}
        for row in rows:
            try:
                sa = db.sas_from_rows([row], self.known_classes)[0]
            except KgcopError as exc:   # a bad row written by someone else: reported, not applied
                self.stats["errors"] += 1
                self.stats["last_error"] = exc.problem.message
                continue
            out[sa.id] = (sa, row[5])
        return out


# --------------------------------------------------------------------------------------------- shared map
@dataclass
class SharedStats:
    """Figures of a :class:`SharedMap`'s life (all times in seconds unless named otherwise)."""

    polls: int = 0
    changes_applied: int = 0
    rejected: list[str] = field(default_factory=list)
    #: notification arrival -> applied in poll(), per change of another robot or a fleet manager
    apply_latency: list[float] = field(default_factory=list)
    #: injected BA committed (the row's created_at, database clock) -> in this robot's behavior map
    #: (wall clock; the database runs on the same machine in the tests and benchmarks)
    inject_latency: list[float] = field(default_factory=list)
    #: the same, up to the row being fetched into the mailbox (without the wait for the next poll)
    inject_transport: list[float] = field(default_factory=list)
    #: time spent inside poll() / publish(), per call
    poll_time: list[float] = field(default_factory=list)
    publish_time: list[float] = field(default_factory=list)


class SharedMap:
    """One robot's behavior map bound to the shared map in ``url`` (see the module docstring).

    ``bm``: the robot's behavior map, built from knowledge whose SAs were loaded from the same database
    (:func:`kgcop.store.knowledge.compile_with_store`); ``robot_id``: the robot's name in the fleet (its
    rows are ``<robot_id>/<local id>`` with ``owner = robot_id``); ``share``: classes of displaceable SAs
    to publish; ``evaluate``: run static FSQs in PostGIS at regenerations (``tsq``: see
    :class:`~kgcop.store.evaluator.PostGISEvaluator`); ``queue_size``: bound of the writer's queue.

    Use between ticks: ``poll(now)`` before :meth:`ControlLoop.tick`, ``publish()`` after it; both never wait
    on the database. ``close()`` removes the robot's rows and returns the figures.
    """

    def __init__(self, url: str, bm: Any, *, robot_id: str = "robot", share: Sequence[str] = DEFAULT_SHARE,
                 evaluate: bool = True, tsq: str = "shapely", queue_size: int = 64, listen_interval: float = 0.0):
        if not isinstance(robot_id, str) or not robot_id or "/" in robot_id or len(robot_id) > 64:
            raise KgcopError(f"robot id {robot_id!r} must be a short name without '/'", node="robot_id")
        self.url = url
        self.shown = redact(url)
        self.bm = bm
        self.robot_id = robot_id
        self.share = frozenset(share)
        self.stats = SharedStats()
        #: the static map as the database holds it (SA id -> SA), shared with the evaluator
        self.reference: dict[str, SA] = {sa.id: sa for sa in bm.knowledge.sas if not sa.displaceable}
        self._map_displaceable = {sa.id for sa in bm.knowledge.sas if sa.displaceable}
        #: ids of displaceable SAs in the behavior map that came from the database (others' rows)
        self._remote: set[str] = set()
        #: local id -> WKB + annotations last handed to the writer
        self._published: dict[str, tuple[bytes, str]] = {}
        self._injected: dict[str, str] = {}   # database BA id -> behavior map id
        self.evaluator = PostGISEvaluator(PostGISMap(url, purpose=f"kgcop-evaluator-{robot_id}"),
                                          reference=self.reference, tsq=tsq) if evaluate else None
        if self.evaluator is not None:
            bm.evaluator = self.evaluator
        self.writer = AsyncWriter(url, origin=robot_id, queue_size=queue_size, purpose=f"kgcop-writer-{robot_id}")
        self.listener = ChangeListener(url, origin=robot_id, known_classes=bm.vocabulary.classes,
                                       min_interval=listen_interval, purpose=f"kgcop-listener-{robot_id}")
        self._started = False
        self._closed = False
        # safety net: run at garbage collection or interpreter exit if close() was not called
        self._finalizer = weakref.finalize(self, _close_quietly, self.writer, self.listener, url, robot_id)

    # -- lifecycle ----------------------------------------------------------------------------------------
    def start(self, now: float | None = None) -> Self:
        """Start the threads and take in what the database holds now besides the map (others' SAs,
        injected BAs). Blocks (once, before the first tick); DatabaseUnavailable if unreachable."""
        if self._started:
            return self
        with PostGISMap(self.url, purpose=f"kgcop-start-{self.robot_id}") as db:
            db.remove_owned(self.robot_id)   # rows a robot of this id left behind (it was killed)
        self.listener.start()      # LISTEN first: nothing committed after this point is missed
        self.writer.start()
        if self.evaluator is not None:
            self.evaluator.db.execute("select 1")   # connect now, not in the tick of the first regeneration
        self._started = True
        db = PostGISMap(self.url, purpose=f"kgcop-start-{self.robot_id}")
        try:
            rows = db.execute("select id, classes, annotations, displaceable, ST_AsBinary(geom), owner "
                              "from kgcop.sa where owner is distinct from %s and (owner is not null or displaceable)",
                              (self.robot_id,)).fetchall()
            sas = dict(zip((r[0] for r in rows), zip(db.sas_from_rows(rows, self.bm.vocabulary.classes),
                                                     (r[5] for r in rows))))
            bas = db.load_bas()
        finally:
            db.close()
        t = time.perf_counter()
        changes = [_Change("sa", i, row, None, t) for i, row in sas.items()]
        changes += [_Change("ba", b.id, b, None, t) for b in bas]
        self._apply([], changes, time.monotonic() if now is None else now, count=False)
        return self

    def __enter__(self) -> Self:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> dict[str, Any]:
        """Stop the threads, delete this robot's rows, close the connections; returns :meth:`report`."""
        if not self._closed:
            self._closed = True
            self.writer.stop()
            self.listener.stop()
            if self.evaluator is not None:
                self.evaluator.db.close()
            self._finalizer.detach()
            try:
                with PostGISMap(self.url, purpose=f"kgcop-stop-{self.robot_id}") as db:
                    db.remove_owned(self.robot_id)
            except KgcopError as exc:
                self.stats.rejected.append(f"could not remove this robot's rows: {exc.problem.message}")
        return self.report()

    # -- between ticks ------------------------------------------------------------------------------------
    def poll(self, now: float | None = None) -> int:
        """Apply what the listener fetched since the last call; never waits. Returns the changes applied."""
        t0 = time.perf_counter()
        snaps, changes = self.listener.take()
        n = self._apply(snaps, changes, time.monotonic() if now is None else now) if (snaps or changes) else 0
        self.stats.polls += 1
        self.stats.poll_time.append(time.perf_counter() - t0)
        return n

    def publish(self) -> bool:
        """Hand this robot's shared displaceable SAs to the writer if they changed; never waits."""
        t0 = time.perf_counter()
        store = self.bm.store
        vocab = self.bm.vocabulary
        robot = self.bm.robot_id     # always this robot's footprint, also when the map's own Robot SA is used
        mine = list({sa.id: sa for cls in sorted(self.share) for sa in store.displaceable_by_class(cls)
                     if sa.id not in self._remote and (sa.id not in self._map_displaceable or sa.id == robot)
                     }.values())
        upserts: dict[str, tuple[Any, ...]] = {}
        seen = set()
        if mine:
            wkbs = shapely.to_wkb([sa.geometry for sa in mine])
            for sa, wkb in zip(mine, wkbs):
                seen.add(sa.id)
                ann = annotations_to_json(sa.annotations)
                if self._published.get(sa.id) == (wkb, ann):
                    continue
                self._published[sa.id] = (wkb, ann)
                classes = sorted(sa.classes)
                if sa.id == self.bm.robot_id:
                    classes = sorted(vocab.closure(KG + "Robot"))
                upserts[self._db_id(sa.id)] = (self._db_id(sa.id), classes, ann, wkb, self.robot_id)
        gone = [i for i in self._published if i not in seen]
        for i in gone:
            del self._published[i]
        ok = True
        if upserts or gone:
            ok = self.writer.submit(upserts, [self._db_id(i) for i in gone])
        self.stats.publish_time.append(time.perf_counter() - t0)
        return ok

    def _db_id(self, local_id: str) -> str:
        return f"{self.robot_id}/{local_id}"

    # -- applying changes ---------------------------------------------------------------------------------
    def _apply(self, snaps: list[_Snapshot], changes: list[_Change], now: float, count: bool = True) -> int:
        bm = self.bm
        n = 0
        for snap in snaps:   # a reload: what is not in it was deleted
            if snap.table == "sa":
                for sid in sorted(self._remote - snap.ids):
                    n += self._remove_sa(sid)
                for sid in sorted(set(self.reference) - snap.ids):
                    n += self._remove_sa(sid)
            else:
                for bid in sorted(set(self._injected) - snap.ids):
                    n += self._remove_ba(bid)
        t = time.perf_counter()
        for c in changes:
            try:
                if c.table == "sa":
                    n += self._apply_sa(c)
                else:
                    n += self._apply_ba(c, now)
            except KgcopError as exc:
                self.stats.rejected.append(f"{c.table} {c.id}: {exc.problem.message}")
                continue
            if count and c.sent is not None:
                self.stats.apply_latency.append(t - c.sent)
        if n:
            bm._bas_cache = None
        if count:
            self.stats.changes_applied += n
        return n

    def _apply_sa(self, c: _Change) -> int:
        bm = self.bm
        store = bm.store
        if c.row is None:
            return self._remove_sa(c.id)
        sa, owner = c.row
        if owner == self.robot_id:
            return 0          # this robot's own row (an echo at start): it is the source of truth
        if sa.displaceable:
            if sa.id in self.reference:           # a map SA became displaceable: drop the static one
                self._remove_sa(sa.id)
            vocab = bm.vocabulary
            classes = sa.classes
            if KG + "Robot" in classes and owner is not None:   # another robot's footprint
                classes = (classes - vocab.closure(KG + "Robot")) | vocab.closure(KG + "OtherRobot")
            # its most specific class (an SA of several unrelated classes keeps the most specific one's closure)
            cls = max(classes, key=lambda k: (len(vocab.closure(k)), k))
            if sa.id in store and store.get(sa.id).displaceable:
                local = store.get(sa.id)
                if local.classes != vocab.closure(cls):
                    bm.remove_displaceable(sa.id)
                else:
                    local.annotations.clear()
                    local.annotations.update(sa.annotations)
                    bm.update_displaceable(sa.id, sa.geometry)
                    return 1
            bm.add_displaceable(sa.id, cls, sa.geometry, sa.annotations)
            self._remote.add(sa.id)
            return 1
        # a static SA of the map: keep the robot's own destination
        if sa.id in self._remote:
            bm.remove_displaceable(sa.id)
            self._remote.discard(sa.id)
        dest = bm.vocabulary.closure(KG + "Destination") - bm.vocabulary.closure(KG + "Goal")
        ref = self.reference.get(sa.id)
        if ref is not None and ref.classes == sa.classes and ref.annotations == sa.annotations and \
                bool(shapely.equals_exact(ref.geometry, sa.geometry, tolerance=0.0)):
            return 0          # unchanged (a reload after a push of the same map): nothing to regenerate
        self.reference[sa.id] = sa
        local = store.get(sa.id) if sa.id in store else None
        if local is not None and not local.displaceable:
            classes = sa.classes | (local.classes & dest if KG + "Destination" in local.classes else frozenset())
            new = store.replace(sa.id, geometry=sa.geometry, classes=classes)
            new.annotations.clear()
            new.annotations.update(sa.annotations)
        else:
            if local is not None:
                bm.remove_sa(sa.id)
            store.add(SA(sa.id, sa.classes, sa.geometry, False, dict(sa.annotations)))
        return 1

    def _remove_sa(self, sid: str) -> int:
        bm = self.bm
        self.reference.pop(sid, None)
        self._remote.discard(sid)
        if sid in bm.store:
            bm.remove_sa(sid)
            return 1
        return 0

    def _apply_ba(self, c: _Change, now: float) -> int:
        bm = self.bm
        n = self._remove_ba(c.id) if c.id in self._injected else 0
        stored = c.row
        if stored is None:
            return n
        remaining = stored.remaining
        if remaining is not None:
            remaining -= time.perf_counter() - c.fetched      # time spent in the mailbox
            if remaining <= 0:
                return n
        ba = {**stored.ba, "id": INJECTED_PREFIX + stored.id}
        try:
            self._injected[stored.id] = bm.inject(ba, lifetime=remaining, now=now)
        except KgcopError as exc:
            raise exc.at(redact(self.url) + " (kgcop.behavior_area)", stored.id) from None
        if c.sent is not None and stored.created is not None:
            self.stats.inject_latency.append(time.time() - stored.created)
            self.stats.inject_transport.append(c.fetched_wall - stored.created)
        return n + 1

    def _remove_ba(self, bid: str) -> int:
        local = self._injected.pop(bid, None)
        if local is not None and local in self.bm.injected_ids:
            self.bm.remove_injected(local)
            return 1
        return 0

    # -- figures ----------------------------------------------------------------------------------------------
    def report(self) -> dict[str, Any]:
        """Figures: latencies (ms), counts, the writer's and listener's statistics, the evaluator's."""
        ms = (lambda xs: None if not xs else {k: (v * 1e3 if k != "n" else v) for k, v in _percentiles(xs).items()})
        return {
            "robot_id": self.robot_id, "url": self.shown,
            "polls": self.stats.polls, "changes_applied": self.stats.changes_applied,
            "rejected": list(self.stats.rejected),
            "apply_latency_ms": ms(self.stats.apply_latency),
            "inject_latency_ms": ms(self.stats.inject_latency),
            "inject_transport_ms": ms(self.stats.inject_transport),
            "poll_ms": ms(self.stats.poll_time), "publish_ms": ms(self.stats.publish_time),
            "write_latency_ms": ms(self.writer.latencies),
            "writer": dict(self.writer.stats), "listener": {k: v for k, v in self.listener.stats.items()
                                                           if k != "start_error"},
            "evaluator": dict(self.evaluator.stats) if self.evaluator is not None else None,
        }


def _close_quietly(writer: AsyncWriter, listener: ChangeListener, url: str, robot_id: str) -> None:
    """Safety net at interpreter exit (or garbage collection) for a SharedMap not closed."""
    try:
        writer.stop(1.0)
        listener.stop(1.0)
        with PostGISMap(url, purpose=f"kgcop-stop-{robot_id}") as db:
            db.remove_owned(robot_id)
    except Exception:  # noqa: BLE001, S110 - best effort at exit: nothing to report to
        pass
