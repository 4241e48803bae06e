//! The results store: one schema, kept by numbered migrations (the
//! `schema_version` table), with the same rows in SQLite (the default: one
//! file, WAL, the bundled library) and in PostgreSQL (`postgres://…`).
//!
//! A result is committed once: its id is the capture's hash
//! ([`crate::id`]), the insert does nothing when the id is already there and
//! the stored row is answered instead, so a capture re-sent after a crash is
//! never stored twice. A result and its part's new state are committed in
//! one transaction, so a part never counts a frame the store lost.
//!
//! SQLite's WAL is checkpointed by a thread of the store with its own
//! connection (`PRAGMA wal_checkpoint(PASSIVE)` every
//! [`CHECKPOINT_PERIOD`]), not by the committing thread: an automatic
//! checkpoint inside a commit copies megabytes and syncs the database file
//! while every worker waits for the store (the one commit that runs it is
//! the slowest of its thousand).
//!
//! Commits are grouped ([`Store::commit`]): a caller that finds another's
//! transaction in progress queues its result and waits; when that
//! transaction ends, the next caller in line commits every queued result in
//! one transaction, so one sync to the disk (SQLite `synchronous = FULL`,
//! about 3.4 ms on this project's VM) serves all of them instead of each
//! waiting for its own in turn. Each caller is answered only once its own
//! result is durable, with its own row, as before. A batch that fails is
//! committed again one result at a time, so one bad result fails alone.
//!
//! Both backends run the same SQL text (PostgreSQL's `$N` placeholders;
//! SQLite reads them as `?N`). The connection sits behind a mutex: SQLite
//! has one writer anyway, and the station's commits are short.

use std::collections::HashMap;
use std::sync::{Condvar, LazyLock, Mutex, MutexGuard, PoisonError};
use std::time::{SystemTime, UNIX_EPOCH};

use crate::{Result, StationError};

/// The migrations, in order; `schema_version` holds the last one applied.
const MIGRATIONS: &[(i64, &str)] = &[(
    1,
    "CREATE TABLE results (
        id TEXT PRIMARY KEY,
        seq BIGINT NOT NULL UNIQUE,
        source TEXT NOT NULL,
        part TEXT,
        kind TEXT NOT NULL,
        ok BOOLEAN NOT NULL,
        verdict TEXT,
        result TEXT NOT NULL,
        committed_at_us BIGINT NOT NULL
    );
    CREATE INDEX results_part ON results (part);
    CREATE TABLE parts (
        part TEXT PRIMARY KEY,
        source TEXT NOT NULL,
        expected BIGINT NOT NULL,
        inspected BIGINT NOT NULL,
        warned BOOLEAN NOT NULL,
        verdict TEXT NOT NULL,
        deciding TEXT,
        last_frame_us BIGINT NOT NULL,
        updated_at_us BIGINT NOT NULL
    );",
)];

/// The schema version this build writes.
pub const SCHEMA_VERSION: i64 = 1;

const RESULT_COLUMNS: &str = "id, seq, source, part, kind, ok, verdict, result, committed_at_us";
const PART_COLUMNS: &str = "part, source, expected, inspected, warned, verdict, deciding, last_frame_us, updated_at_us";

const INSERT_RESULT: &str = "INSERT INTO results (id, seq, source, part, kind, ok, verdict, result, committed_at_us)
    SELECT CAST($1 AS TEXT), COALESCE(MAX(seq), 0) + 1, CAST($2 AS TEXT), CAST($3 AS TEXT), CAST($4 AS TEXT),
    CAST($5 AS BOOLEAN), CAST($6 AS TEXT), CAST($7 AS TEXT), CAST($8 AS BIGINT) FROM results WHERE true
    ON CONFLICT (id) DO NOTHING";
const UPSERT_PART: &str =
    "INSERT INTO parts (part, source, expected, inspected, warned, verdict, deciding, last_frame_us, updated_at_us)
    VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9)
    ON CONFLICT (part) DO UPDATE SET source = excluded.source, expected = excluded.expected,
    inspected = excluded.inspected, warned = excluded.warned, verdict = excluded.verdict,
    deciding = excluded.deciding, last_frame_us = excluded.last_frame_us, updated_at_us = excluded.updated_at_us";

/// A result to commit.
#[derive(Debug, Clone, PartialEq)]
pub struct NewResult {
    /// The capture's id.
    pub id: String,
    /// The source it came from.
    pub source: String,
    /// Its part, when the sidecar named one.
    pub part: Option<String>,
    /// The source's kind (`bead`, `butt-joint`, `spot`).
    pub kind: String,
    /// Whether the capture was measured.
    pub ok: bool,
    /// The bead verdict, the joint label or the failure mode.
    pub verdict: Option<String>,
    /// The §4 result object, as JSON text.
    pub result: String,
}

/// A [`ResultRow`] from a row of [`RESULT_COLUMNS`] in their order, with the
/// driver's getter (`get` for rusqlite, `try_get` for postgres): the one
/// list of the columns' fields for both stores.
macro_rules! result_row {
    ($r:ident, $get:ident) => {
        ResultRow {
            id: $r.$get(0)?,
            seq: $r.$get(1)?,
            source: $r.$get(2)?,
            part: $r.$get(3)?,
            kind: $r.$get(4)?,
            ok: $r.$get(5)?,
            verdict: $r.$get(6)?,
            result: $r.$get(7)?,
            committed_at_us: $r.$get(8)?,
        }
    };
}

/// A [`PartRow`] from a row of [`PART_COLUMNS`], as [`result_row!`].
macro_rules! part_row {
    ($r:ident, $get:ident) => {
        PartRow {
            part: $r.$get(0)?,
            source: $r.$get(1)?,
            expected: $r.$get(2)?,
            inspected: $r.$get(3)?,
            warned: $r.$get(4)?,
            verdict: $r.$get(5)?,
            deciding: $r.$get(6)?,
            last_frame_us: $r.$get(7)?,
            updated_at_us: $r.$get(8)?,
        }
    };
}

/// The values of [`INSERT_RESULT`] (`$r` a [`NewResult`]) or [`UPSERT_PART`]
/// (`$p` a [`PartRow`]), `$now` the commit's time, as an array of the
/// driver's parameter type `$dyn`: the one list for both stores.
macro_rules! result_values {
    ($r:expr, $now:expr, $dyn:ty) => {
        [&$r.id as &$dyn, &$r.source, &$r.part, &$r.kind, &$r.ok, &$r.verdict, &$r.result, &$now]
    };
}

/// See [`result_values!`].
macro_rules! part_values {
    ($p:expr, $now:expr, $dyn:ty) => {
        [
            &$p.part as &$dyn,
            &$p.source,
            &$p.expected,
            &$p.inspected,
            &$p.warned,
            &$p.verdict,
            &$p.deciding,
            &$p.last_frame_us,
            &$now,
        ]
    };
}

type SqliteValue = dyn rusqlite::ToSql;
type PgValue = dyn postgres::types::ToSql + Sync;

/// A stored result.
#[derive(Debug, Clone, PartialEq)]
pub struct ResultRow {
    /// The capture's id.
    pub id: String,
    /// Order of commit, from 1.
    pub seq: i64,
    /// The source.
    pub source: String,
    /// The part.
    pub part: Option<String>,
    /// The source's kind.
    pub kind: String,
    /// Whether the capture was measured.
    pub ok: bool,
    /// Verdict, label or failure mode.
    pub verdict: Option<String>,
    /// The §4 result object, as JSON text.
    pub result: String,
    /// When it was committed (µs since the Unix epoch).
    pub committed_at_us: i64,
}

/// A stored part.
#[derive(Debug, Clone, PartialEq)]
pub struct PartRow {
    /// The part's id (the sidecar's `part`).
    pub part: String,
    /// The source whose rules decide it.
    pub source: String,
    /// Frames that complete it.
    pub expected: i64,
    /// Frames inspected.
    pub inspected: i64,
    /// Whether a frame warned.
    pub warned: bool,
    /// `open`, `accept`, `warn`, `reject` or `incomplete`.
    pub verdict: String,
    /// The capture that rejected it.
    pub deciding: Option<String>,
    /// Time of its last frame (µs since the epoch).
    pub last_frame_us: i64,
    /// Time of this row (µs since the epoch).
    pub updated_at_us: i64,
}

enum Conn {
    Sqlite(rusqlite::Connection),
    Postgres(Box<postgres::Client>),
}

/// The store: one connection, SQLite or PostgreSQL.
pub struct Store {
    conn: Mutex<Conn>,
    url: String,
    group: Mutex<Group>,
    /// Signalled when a group's transaction ends.
    group_done: Condvar,
    _checkpointer: Option<Checkpointer>,
}

/// A result waiting to be committed with the next group.
struct Pending {
    ticket: u64,
    result: NewResult,
    part: Option<PartRow>,
}

/// The group commit's state (see the module doc).
#[derive(Default)]
struct Group {
    /// Results waiting for the next transaction, in the order they came.
    pending: Vec<Pending>,
    /// Whether a caller is committing a group now.
    committing: bool,
    /// How many results the transaction in progress holds.
    in_flight: usize,
    /// Answers not yet taken by their callers, by ticket.
    done: HashMap<u64, Result<(ResultRow, bool)>>,
    next_ticket: u64,
    /// Transactions that committed results (a group retried one by one counts each).
    transactions: u64,
    /// Results committed by them.
    committed: u64,
}

/// How often the SQLite WAL is checkpointed off the commit path.
pub const CHECKPOINT_PERIOD: std::time::Duration = std::time::Duration::from_millis(500);

/// The thread that checkpoints a SQLite store's WAL; stopped on drop.
struct Checkpointer {
    stop: std::sync::Arc<std::sync::atomic::AtomicBool>,
    handle: Option<std::thread::JoinHandle<()>>,
}

impl Checkpointer {
    fn start(path: &str) -> Result<Self> {
        let c = rusqlite::Connection::open(path).map_err(|e| err(&format!("open {path} (checkpoints)"), e))?;
        c.execute_batch("PRAGMA busy_timeout = 5000;").map_err(|e| err("pragmas", e))?;
        let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let flag = std::sync::Arc::clone(&stop);
        let handle = std::thread::Builder::new()
            .name("station-checkpoint".into())
            .spawn(move || {
                let tick = std::time::Duration::from_millis(20);
                let mut waited = std::time::Duration::ZERO;
                while !flag.load(std::sync::atomic::Ordering::Relaxed) {
                    std::thread::sleep(tick);
                    waited += tick;
                    if waited >= CHECKPOINT_PERIOD {
                        waited = std::time::Duration::ZERO;
                        // A busy or failed checkpoint is tried again at the next period.
                        let _ = c.query_row("PRAGMA wal_checkpoint(PASSIVE)", [], |_| Ok(()));
                    }
                }
            })
            .map_err(|e| StationError::Io { path: "checkpoint thread".into(), source: e })?;
        Ok(Self { stop, handle: Some(handle) })
    }
}

impl Drop for Checkpointer {
    fn drop(&mut self) {
        self.stop.store(true, std::sync::atomic::Ordering::Relaxed);
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}

impl std::fmt::Debug for Store {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Store").field("url", &self.url).finish()
    }
}

fn err(what: &str, e: impl std::fmt::Display) -> StationError {
    StationError::Store { what: what.to_string(), message: e.to_string() }
}

/// Microseconds since the Unix epoch.
pub fn now_us() -> i64 {
    SystemTime::now().duration_since(UNIX_EPOCH).map(|d| d.as_micros() as i64).unwrap_or(0)
}

/// SQLite's spelling of the shared SQL: `$N` -> `?N`.
fn sqlite_sql(sql: &str) -> String {
    sql.replace('$', "?")
}

static SQLITE_INSERT_RESULT: LazyLock<String> = LazyLock::new(|| sqlite_sql(INSERT_RESULT));
static SQLITE_UPSERT_PART: LazyLock<String> = LazyLock::new(|| sqlite_sql(UPSERT_PART));
static SELECT_RESULT: LazyLock<String> =
    LazyLock::new(|| format!("SELECT {RESULT_COLUMNS} FROM results WHERE id = $1"));
static SQLITE_SELECT_RESULT: LazyLock<String> = LazyLock::new(|| sqlite_sql(&SELECT_RESULT));

/// Commits the results of `batch` (and the part of each that is new) in
/// one transaction; each one's stored row and whether it was new, in
/// order. A result stored before, or earlier in the batch, is answered
/// with its stored row and its part is not written.
fn commit_in_one(conn: &mut Conn, batch: &[Pending]) -> Result<Vec<(ResultRow, bool)>> {
    let now = now_us();
    let mut rows = Vec::with_capacity(batch.len());
    match conn {
        Conn::Sqlite(c) => {
            let tx = c.transaction().map_err(|e| err("begin", e))?;
            for p in batch {
                let r = &p.result;
                let n = tx
                    .prepare_cached(&SQLITE_INSERT_RESULT)
                    .and_then(|mut st| st.execute(&result_values!(r, now, SqliteValue)[..]))
                    .map_err(|e| err("insert result", e))?;
                if n == 1
                    && let Some(part) = &p.part
                {
                    tx.prepare_cached(&SQLITE_UPSERT_PART)
                        .and_then(|mut st| st.execute(&part_values!(part, now, SqliteValue)[..]))
                        .map_err(|e| err("write part", e))?;
                }
                let row = tx
                    .prepare_cached(&SQLITE_SELECT_RESULT)
                    .and_then(|mut st| st.query_row([&r.id], |x| Ok(result_row!(x, get))))
                    .map_err(|e| err("read back", e))?;
                rows.push((row, n == 1));
            }
            tx.commit().map_err(|e| err("commit", e))?;
        }
        Conn::Postgres(c) => {
            let mut tx = c.transaction().map_err(|e| err("begin", e))?;
            for p in batch {
                let r = &p.result;
                let n = tx
                    .execute(INSERT_RESULT, &result_values!(r, now, PgValue)[..])
                    .map_err(|e| err("insert result", e))?;
                if n == 1
                    && let Some(part) = &p.part
                {
                    tx.execute(UPSERT_PART, &part_values!(part, now, PgValue)[..]).map_err(|e| err("write part", e))?;
                }
                let row = tx
                    .query_one(SELECT_RESULT.as_str(), &[&r.id])
                    .and_then(|x| Ok(result_row!(x, try_get)))
                    .map_err(|e| err("read back", e))?;
                rows.push((row, n == 1));
            }
            tx.commit().map_err(|e| err("commit", e))?;
        }
    }
    Ok(rows)
}

fn check_schema_name(schema: &str) -> Result<()> {
    if schema.is_empty() || !schema.chars().all(|c| c.is_ascii_alphanumeric() || c == '_') {
        return Err(err("schema", format!("`{schema}` is not a plain schema name (letters, digits, _)")));
    }
    Ok(())
}

impl Store {
    /// Opens (creating and migrating) the store at `url`: `sqlite:PATH`, a
    /// plain path (SQLite), or `postgres://…`.
    pub fn open(url: &str) -> Result<Self> {
        Self::open_with(url, true)
    }

    /// [`Store::open`]; `sync_full` false opens SQLite with `synchronous =
    /// NORMAL` (a commit survives a crash of the station, `kill -9`
    /// included, but the last ones may not survive a power loss), true with
    /// `FULL` (every commit synced to the disk). PostgreSQL ignores it.
    pub fn open_with(url: &str, sync_full: bool) -> Result<Self> {
        if url.starts_with("postgres://") || url.starts_with("postgresql://") {
            Self::open_postgres(url, None)
        } else {
            Self::open_sqlite_with(url.strip_prefix("sqlite:").unwrap_or(url), sync_full)
        }
    }

    /// Opens a SQLite file in WAL mode, `synchronous = FULL`.
    pub fn open_sqlite(path: &str) -> Result<Self> {
        Self::open_sqlite_with(path, true)
    }

    fn open_sqlite_with(path: &str, sync_full: bool) -> Result<Self> {
        let c = rusqlite::Connection::open(path).map_err(|e| err(&format!("open {path}"), e))?;
        let sync = if sync_full { "FULL" } else { "NORMAL" };
        c.execute_batch(&format!(
            "PRAGMA journal_mode = WAL; PRAGMA synchronous = {sync}; PRAGMA busy_timeout = 5000; \
             PRAGMA wal_autocheckpoint = 0;"
        ))
        .map_err(|e| err("pragmas", e))?;
        let checkpointer = Some(Checkpointer::start(path)?);
        let s = Self::new(Conn::Sqlite(c), format!("sqlite:{path}"), checkpointer);
        s.migrate()?;
        Ok(s)
    }

    fn new(conn: Conn, url: String, checkpointer: Option<Checkpointer>) -> Self {
        Self {
            conn: Mutex::new(conn),
            url,
            group: Mutex::new(Group::default()),
            group_done: Condvar::new(),
            _checkpointer: checkpointer,
        }
    }

    /// Opens PostgreSQL; with `schema`, the tables live in that schema
    /// (created when missing), which keeps tests apart.
    pub fn open_postgres(url: &str, schema: Option<&str>) -> Result<Self> {
        let mut c = postgres::Client::connect(url, postgres::NoTls).map_err(|e| err("connect to PostgreSQL", e))?;
        if let Some(s) = schema {
            check_schema_name(s)?;
            c.batch_execute(&format!("CREATE SCHEMA IF NOT EXISTS \"{s}\"; SET search_path TO \"{s}\""))
                .map_err(|e| err("schema", e))?;
        }
        let s = Self::new(Conn::Postgres(Box::new(c)), url.to_string(), None);
        s.migrate()?;
        Ok(s)
    }

    /// Drops a PostgreSQL schema and everything in it (tests' clean-up).
    pub fn drop_postgres_schema(url: &str, schema: &str) -> Result<()> {
        check_schema_name(schema)?;
        let mut c = postgres::Client::connect(url, postgres::NoTls).map_err(|e| err("connect to PostgreSQL", e))?;
        c.batch_execute(&format!("DROP SCHEMA IF EXISTS \"{schema}\" CASCADE")).map_err(|e| err("drop schema", e))
    }

    /// Whether this is the PostgreSQL backend.
    pub fn is_postgres(&self) -> bool {
        matches!(*self.lock(), Conn::Postgres(_))
    }

    fn lock(&self) -> MutexGuard<'_, Conn> {
        // A panic while holding the lock leaves a connection that is still usable.
        self.conn.lock().unwrap_or_else(PoisonError::into_inner)
    }

    fn lock_group(&self) -> MutexGuard<'_, Group> {
        self.group.lock().unwrap_or_else(PoisonError::into_inner)
    }

    /// Transactions that committed results so far, and the results they
    /// committed (their ratio is the mean group size).
    pub fn commit_counts(&self) -> (u64, u64) {
        let g = self.lock_group();
        (g.transactions, g.committed)
    }

    /// The schema version in the store.
    pub fn schema_version(&self) -> Result<i64> {
        let q = "SELECT COALESCE(MAX(version), 0) FROM schema_version";
        match &mut *self.lock() {
            Conn::Sqlite(c) => c.query_row(q, [], |r| r.get(0)).map_err(|e| err("schema version", e)),
            Conn::Postgres(c) => c.query_one(q, &[]).and_then(|r| r.try_get(0)).map_err(|e| err("schema version", e)),
        }
    }

    fn migrate(&self) -> Result<()> {
        let create = "CREATE TABLE IF NOT EXISTS schema_version (version BIGINT NOT NULL)";
        match &mut *self.lock() {
            Conn::Sqlite(c) => c.execute_batch(create).map_err(|e| err("migrate", e))?,
            Conn::Postgres(c) => c.batch_execute(create).map_err(|e| err("migrate", e))?,
        }
        let have = self.schema_version()?;
        if have > SCHEMA_VERSION {
            return Err(err(
                "migrate",
                format!("the store is at schema version {have}, newer than this build's {SCHEMA_VERSION}"),
            ));
        }
        for &(v, sql) in MIGRATIONS.iter().filter(|(v, _)| *v > have) {
            let record = format!("INSERT INTO schema_version (version) VALUES ({v})");
            match &mut *self.lock() {
                Conn::Sqlite(c) => {
                    let tx = c.transaction().map_err(|e| err("migrate", e))?;
                    tx.execute_batch(sql).map_err(|e| err(&format!("migration {v}"), e))?;
                    tx.execute_batch(&record).map_err(|e| err("migrate", e))?;
                    tx.commit().map_err(|e| err("migrate", e))?;
                }
                Conn::Postgres(c) => {
                    let mut tx = c.transaction().map_err(|e| err("migrate", e))?;
                    tx.batch_execute(sql).map_err(|e| err(&format!("migration {v}"), e))?;
                    tx.batch_execute(&record).map_err(|e| err("migrate", e))?;
                    tx.commit().map_err(|e| err("migrate", e))?;
                }
            }
        }
        Ok(())
    }

    /// Commits a result and, when it is new, its part's state, in one
    /// transaction (with the other results waiting at the time: see the
    /// module doc). Returns the stored row and whether it was new; a result
    /// already stored is returned as stored and `part` is not written.
    /// Returns once the result is durable.
    pub fn commit(&self, r: &NewResult, part: Option<&PartRow>) -> Result<(ResultRow, bool)> {
        let mut g = self.lock_group();
        let ticket = g.next_ticket;
        g.next_ticket += 1;
        g.pending.push(Pending { ticket, result: r.clone(), part: part.cloned() });
        loop {
            if let Some(answer) = g.done.remove(&ticket) {
                return answer;
            }
            if g.committing {
                g = self.group_done.wait(g).unwrap_or_else(PoisonError::into_inner);
                continue;
            }
            // This caller commits the group: its own result and every one queued.
            let batch = std::mem::take(&mut g.pending);
            g.committing = true;
            g.in_flight = batch.len();
            drop(g);
            let (answers, transactions) = self.commit_group(&batch);
            g = self.lock_group();
            g.transactions += transactions;
            for (p, a) in batch.iter().zip(answers) {
                g.committed += u64::from(a.is_ok());
                g.done.insert(p.ticket, a);
            }
            g.committing = false;
            g.in_flight = 0;
            self.group_done.notify_all();
        }
    }

    /// Commits `batch` in one transaction, or, when that fails, each result
    /// in a transaction of its own; one answer per result, in order, and the
    /// number of transactions that committed.
    fn commit_group(&self, batch: &[Pending]) -> (Vec<Result<(ResultRow, bool)>>, u64) {
        let mut conn = self.lock();
        match commit_in_one(&mut conn, batch) {
            Ok(rows) => return (rows.into_iter().map(Ok).collect(), 1),
            // Nothing to split: the one result's error.
            Err(e) if batch.len() == 1 => return (vec![Err(e)], 0),
            Err(_) => {}
        }
        let answers: Vec<_> =
            batch.iter().map(|p| commit_in_one(&mut conn, std::slice::from_ref(p)).map(|mut v| v.remove(0))).collect();
        let n = answers.iter().filter(|a| a.is_ok()).count() as u64;
        (answers, n)
    }

    /// Writes a part's state alone (a timeout's `incomplete`).
    pub fn put_part(&self, p: &PartRow) -> Result<()> {
        let now = now_us();
        match &mut *self.lock() {
            Conn::Sqlite(c) => c
                .execute(&SQLITE_UPSERT_PART, &part_values!(p, now, SqliteValue)[..])
                .map(|_| ())
                .map_err(|e| err("write part", e)),
            Conn::Postgres(c) => {
                c.execute(UPSERT_PART, &part_values!(p, now, PgValue)[..]).map(|_| ()).map_err(|e| err("write part", e))
            }
        }
    }

    /// The result with this id.
    pub fn result(&self, id: &str) -> Result<Option<ResultRow>> {
        Ok(self.results_where(&SELECT_RESULT, &[id.to_string()], None)?.into_iter().next())
    }

    /// Up to `limit` results in commit order after the one with id `after`
    /// (from the first without it); `None` when `after` is not stored.
    pub fn results_since(&self, after: Option<&str>, limit: i64) -> Result<Option<Vec<ResultRow>>> {
        let from = match after {
            None => 0,
            Some(id) => match self.result(id)? {
                Some(r) => r.seq,
                None => return Ok(None),
            },
        };
        let q = format!("SELECT {RESULT_COLUMNS} FROM results WHERE seq > $1 ORDER BY seq LIMIT $2");
        self.results_where(&q, &[], Some((from, limit.max(0)))).map(Some)
    }

    /// The ids of a part's captures, in commit order.
    pub fn part_captures(&self, part: &str) -> Result<Vec<String>> {
        let q = format!("SELECT {RESULT_COLUMNS} FROM results WHERE part = $1 ORDER BY seq");
        Ok(self.results_where(&q, &[part.to_string()], None)?.into_iter().map(|r| r.id).collect())
    }

    fn results_where(&self, q: &str, text: &[String], range: Option<(i64, i64)>) -> Result<Vec<ResultRow>> {
        match &mut *self.lock() {
            Conn::Sqlite(c) => {
                let mut st = c.prepare(&sqlite_sql(q)).map_err(|e| err("query results", e))?;
                let map = |r: &rusqlite::Row<'_>| Ok(result_row!(r, get));
                let rows = match (text.first(), range) {
                    (Some(t), _) => st.query_map([t], map),
                    (None, Some((a, b))) => st.query_map([a, b], map),
                    (None, None) => st.query_map([], map),
                }
                .map_err(|e| err("query results", e))?;
                rows.collect::<std::result::Result<Vec<_>, _>>().map_err(|e| err("read results", e))
            }
            Conn::Postgres(c) => {
                let rows = match (text.first(), range) {
                    (Some(t), _) => c.query(q, &[t]),
                    (None, Some((a, b))) => c.query(q, &[&a, &b]),
                    (None, None) => c.query(q, &[]),
                }
                .map_err(|e| err("query results", e))?;
                rows.iter()
                    .map(|r| Ok(result_row!(r, try_get)))
                    .collect::<std::result::Result<Vec<_>, postgres::Error>>()
                    .map_err(|e| err("read results", e))
            }
        }
    }

    /// The part with this id.
    pub fn part(&self, part: &str) -> Result<Option<PartRow>> {
        let q = format!("SELECT {PART_COLUMNS} FROM parts WHERE part = $1");
        Ok(self.parts_where(&q, Some(part))?.into_iter().next())
    }

    /// Every part whose verdict is still `open` (a restart resumes them).
    pub fn open_parts(&self) -> Result<Vec<PartRow>> {
        let q = format!("SELECT {PART_COLUMNS} FROM parts WHERE verdict = 'open' ORDER BY part");
        self.parts_where(&q, None)
    }

    /// Every part, by id.
    pub fn parts(&self) -> Result<Vec<PartRow>> {
        let q = format!("SELECT {PART_COLUMNS} FROM parts ORDER BY part");
        self.parts_where(&q, None)
    }

    fn parts_where(&self, q: &str, part: Option<&str>) -> Result<Vec<PartRow>> {
        match &mut *self.lock() {
            Conn::Sqlite(c) => {
                let mut st = c.prepare(&sqlite_sql(q)).map_err(|e| err("query parts", e))?;
                let map = |r: &rusqlite::Row<'_>| Ok(part_row!(r, get));
                let rows = match part {
                    Some(p) => st.query_map([p], map),
                    None => st.query_map([], map),
                }
                .map_err(|e| err("query parts", e))?;
                rows.collect::<std::result::Result<Vec<_>, _>>().map_err(|e| err("read parts", e))
            }
            Conn::Postgres(c) => {
                let rows = match part {
                    Some(p) => c.query(q, &[&p]),
                    None => c.query(q, &[]),
                }
                .map_err(|e| err("query parts", e))?;
                rows.iter()
                    .map(|r| Ok(part_row!(r, try_get)))
                    .collect::<std::result::Result<Vec<_>, postgres::Error>>()
                    .map_err(|e| err("read parts", e))
            }
        }
    }
}

#[cfg(test)]
mod tests;
