use super::*;

/// The real PostgreSQL every machine of the project runs (trust auth).
const PG_URL: &str = "postgres://postgres@127.0.0.1:5432/test";

fn new(id: &str, part: Option<&str>, ok: bool, verdict: &str) -> NewResult {
    NewResult {
        id: id.into(),
        source: "cam".into(),
        part: part.map(str::to_string),
        kind: "bead".into(),
        ok,
        verdict: ok.then(|| verdict.to_string()),
        result: format!("{{\"capture\":\"{id}.png\",\"ok\":{ok}}}"),
    }
}

fn part_row(part: &str, inspected: i64, verdict: &str) -> PartRow {
    PartRow {
        part: part.into(),
        source: "cam".into(),
        expected: 60,
        inspected,
        warned: false,
        verdict: verdict.into(),
        deciding: None,
        last_frame_us: 7,
        updated_at_us: 0,
    }
}

/// The same sequence of commits on any backend; returns what it stored,
/// times blanked (they differ between runs).
fn exercise(s: &Store) -> Result<(Vec<ResultRow>, Vec<PartRow>)> {
    assert_eq!(s.schema_version()?, SCHEMA_VERSION);
    let (a, fresh) = s.commit(&new("aa", Some("v1"), true, "accept"), Some(&part_row("v1", 1, "open")))?;
    assert!(fresh);
    assert_eq!(a.seq, 1);
    let (b, _) = s.commit(&new("bb", None, false, ""), None)?;
    assert_eq!((b.seq, b.ok, b.verdict.as_deref()), (2, false, None));
    // The same capture again: stored once, answered with the stored row, its part untouched.
    let (again, fresh) = s.commit(&new("aa", Some("v1"), true, "reject"), Some(&part_row("v1", 99, "reject")))?;
    assert!(!fresh);
    assert_eq!(again, a);
    s.commit(&new("cc", Some("v1"), true, "reject"), Some(&part_row("v1", 2, "reject")))?;
    let all = s.results_since(None, 100)?.unwrap_or_default();
    assert_eq!(all.iter().map(|r| r.id.as_str()).collect::<Vec<_>>(), ["aa", "bb", "cc"]);
    let after = s.results_since(Some("aa"), 1)?.unwrap_or_default();
    assert_eq!(after.iter().map(|r| r.id.as_str()).collect::<Vec<_>>(), ["bb"]);
    assert_eq!(s.results_since(Some("zz"), 10)?, None, "an unknown `since` is told apart from an empty page");
    assert_eq!(s.part_captures("v1")?, ["aa", "cc"]);
    let p = s.part("v1")?.ok_or_else(|| err("test", "part v1 missing"))?;
    assert_eq!((p.inspected, p.verdict.as_str()), (2, "reject"));
    s.put_part(&part_row("v2", 0, "open"))?;
    assert_eq!(s.open_parts()?.iter().map(|p| p.part.as_str()).collect::<Vec<_>>(), ["v2"]);
    let blank_r = |mut r: ResultRow| {
        r.committed_at_us = 0;
        r
    };
    let blank_p = |mut p: PartRow| {
        p.updated_at_us = 0;
        p
    };
    Ok((all.into_iter().map(blank_r).collect(), s.parts()?.into_iter().map(blank_p).collect()))
}

#[test]
fn sqlite_and_postgres_hold_the_same_rows() -> Result<()> {
    let dir = tempfile::tempdir().map_err(|e| err("tempdir", e))?;
    let path = dir.path().join("station.db");
    let path = path.to_str().ok_or_else(|| err("test", "temp path is not UTF-8"))?;
    let sqlite = exercise(&Store::open(&format!("sqlite:{path}"))?)?;
    // Reopening keeps the rows and does not migrate twice.
    let reopened = Store::open(&format!("sqlite:{path}"))?;
    assert_eq!(reopened.schema_version()?, SCHEMA_VERSION);
    assert_eq!(reopened.results_since(None, 100)?.map(|v| v.len()), Some(3));

    let schema = format!("store_test_{}", std::process::id());
    let pg = Store::open_postgres(PG_URL, Some(&schema)).and_then(|s| exercise(&s));
    let dropped = Store::drop_postgres_schema(PG_URL, &schema);
    let pg = pg?;
    dropped?;
    assert_eq!(sqlite, pg);
    Ok(())
}

/// Holds the store's connection while `results` are committed from as many
/// threads, until every one of them is queued behind it; then lets them
/// go. Returns each thread's answer, in the order of `results`.
fn commit_behind_a_busy_connection(s: &Store, results: &[NewResult]) -> Vec<Result<(ResultRow, bool)>> {
    std::thread::scope(|scope| {
        let busy = s.lock();
        let handles: Vec<_> = results.iter().map(|r| scope.spawn(move || s.commit(r, None))).collect();
        let deadline = std::time::Instant::now() + std::time::Duration::from_secs(20);
        loop {
            let g = s.lock_group();
            if g.pending.len() + g.in_flight == results.len() || std::time::Instant::now() > deadline {
                break;
            }
            drop(g);
            std::thread::sleep(std::time::Duration::from_millis(2));
        }
        drop(busy);
        handles.into_iter().map(|h| h.join().unwrap_or_else(|_| Err(err("test", "a committer panicked")))).collect()
    })
}

#[test]
fn commits_queued_behind_a_transaction_go_in_one_group() -> Result<()> {
    let dir = tempfile::tempdir().map_err(|e| err("tempdir", e))?;
    let path = dir.path().join("station.db");
    let s = Store::open(&format!("sqlite:{}", path.display()))?;
    // Eight captures, the fifth sent twice.
    let mut results: Vec<_> = (0..8).map(|i| new(&format!("id{i}"), None, true, "accept")).collect();
    results.push(new("id4", None, true, "reject"));
    let answers = commit_behind_a_busy_connection(&s, &results).into_iter().collect::<Result<Vec<_>>>()?;
    // The first caller's transaction waited for the connection; every other
    // one queued behind it and went in the next: two transactions at most.
    let (transactions, committed) = s.commit_counts();
    assert!(transactions <= 2, "{transactions} transactions for 9 commits");
    assert_eq!(committed, 9);
    assert_eq!(answers.iter().filter(|(_, fresh)| *fresh).count(), 8, "the repeated capture is stored once");
    // The two threads with id4 raced into the queue: whichever went first
    // is stored, the other is answered with its row.
    let ((a, a_fresh), (b, b_fresh)) = (&answers[4], &answers[8]);
    assert_eq!(a, b, "the repeat is answered with the stored row");
    assert_ne!(a_fresh, b_fresh, "one of the two is stored, the other answered from the store");
    let stored = if *a_fresh { &results[4] } else { &results[8] };
    assert_eq!(a.verdict, stored.verdict);
    let mut seqs: Vec<i64> = answers.iter().filter(|(_, f)| *f).map(|(r, _)| r.seq).collect();
    seqs.sort_unstable();
    assert_eq!(seqs, (1..=8).collect::<Vec<_>>());
    // What each caller was answered is what is stored.
    for (row, _) in &answers {
        assert_eq!(s.result(&row.id)?.as_ref(), Some(row));
    }
    Ok(())
}

#[test]
fn a_result_that_cannot_be_stored_fails_alone_in_its_group() -> Result<()> {
    let schema = format!("store_group_test_{}", std::process::id());
    let s = Store::open_postgres(PG_URL, Some(&schema))?;
    // PostgreSQL refuses a NUL character in text: the whole group's
    // transaction fails, and each result is then committed alone.
    let mut bad = new("bad", None, true, "accept");
    bad.result = "{\"capture\":\"bad\u{0}.png\"}".into();
    let results = [new("a", None, true, "accept"), bad, new("c", None, false, "")];
    let answers = commit_behind_a_busy_connection(&s, &results);
    let stored = s.results_since(None, 10);
    Store::drop_postgres_schema(PG_URL, &schema)?;
    assert!(answers[0].as_ref().is_ok_and(|(_, fresh)| *fresh), "{:?}", answers[0]);
    assert!(answers[1].as_ref().is_err_and(|e| e.to_string().contains("insert result")), "{:?}", answers[1]);
    assert!(answers[2].as_ref().is_ok_and(|(_, fresh)| *fresh), "{:?}", answers[2]);
    let mut ids: Vec<String> = stored?.unwrap_or_default().into_iter().map(|r| r.id).collect();
    ids.sort();
    assert_eq!(ids, ["a", "c"]);
    Ok(())
}
