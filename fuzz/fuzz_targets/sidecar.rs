//! The sidecar parser (`data::capture::parse_sidecar`) and its typed truth
//! accessors on arbitrary text. An accepted sidecar must survive the writer's
//! serialisation: what `save_sidecar` writes parses back to the same fields.
#![no_main]

use std::path::Path;

use libfuzzer_sys::fuzz_target;

fuzz_target!(|bytes: &[u8]| {
    let Ok(text) = std::str::from_utf8(bytes) else { return };
    let origin = Path::new("fuzz.json");
    let Ok(s) = data::capture::parse_sidecar(text, origin) else { return };
    let _ = s.bead_truth();
    let _ = s.joint_truth();
    let written = match serde_json::to_string_pretty(&s) {
        Ok(t) => t,
        Err(e) => panic!("an accepted sidecar does not serialise: {e}"),
    };
    let back = match data::capture::parse_sidecar(&written, origin) {
        Ok(b) => b,
        Err(e) => panic!("the written sidecar does not parse back: {e}\n{written}"),
    };
    assert_eq!(
        (back.kind, &back.calibration, &back.light, back.sequence, back.timestamp_us),
        (s.kind, &s.calibration, &s.light, s.sequence, s.timestamp_us),
        "the written sidecar reads back other fields"
    );
    assert_eq!(back.truth.is_some(), s.truth.is_some(), "the truth was lost or made up on writing");
});
