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
