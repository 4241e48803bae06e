//! A part's verdict from its frames, after the LPG-vessel paper (Cruz et al.
//! 2020): before welding a vessel is rejected at its first misaligned frame;
//! after welding it is rejected at the first rejected bead frame, warned if
//! any frame warned, and accepted once the configured number of frames (60
//! in the paper) has been inspected. A part still short of frames a timeout
//! after its last frame is `incomplete`; until then it is `open`. A frame
//! that could not be inspected is a missing frame: it does not count.
//!
//! Pure logic: the engine feeds it frames and the clock.

use serde::{Deserialize, Serialize};

/// The verdict of one inspected frame, as the part rules read it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FrameVerdict {
    /// Within limits (a bead) or aligned (a joint) or a normal nugget.
    Accept,
    /// Accepted with a warning (a bead near its limits, a joint that needs a second look).
    Warn,
    /// Out of limits, misaligned, or a failure mode.
    Reject,
    /// The frame could not be inspected: it counts as missing.
    Failed,
    /// A stream took the frame without a measurement of its own (a laser
    /// frame's plane, a multipass frame waiting for the frame that closes
    /// its set): neither inspected nor missing.
    Pending,
}

/// A part's verdict.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PartVerdict {
    /// Frames are still expected.
    Open,
    /// Every frame inspected, none warned or rejected.
    Accept,
    /// Every frame inspected, one at least warned.
    Warn,
    /// A frame rejected it.
    Reject,
    /// Frames were missing when the timeout passed.
    Incomplete,
}

impl PartVerdict {
    /// The name used in the store and the API.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Open => "open",
            Self::Accept => "accept",
            Self::Warn => "warn",
            Self::Reject => "reject",
            Self::Incomplete => "incomplete",
        }
    }

    /// Parses a stored name.
    pub fn parse(s: &str) -> Option<Self> {
        [Self::Open, Self::Accept, Self::Warn, Self::Reject, Self::Incomplete].into_iter().find(|v| v.as_str() == s)
    }

    /// Whether the verdict is final.
    pub fn is_decided(self) -> bool {
        self != Self::Open
    }
}

/// A part's progress.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PartState {
    /// Frames that complete the part.
    pub expected: u32,
    /// Frames inspected so far (failed frames excluded).
    pub inspected: u32,
    /// Whether an inspected frame warned.
    pub warned: bool,
    /// The verdict so far.
    pub verdict: PartVerdict,
    /// The capture that decided a reject, when one did.
    pub deciding: Option<String>,
    /// Time of the last frame (µs, the engine's clock).
    pub last_frame_us: i64,
}

impl PartState {
    /// A part expecting `expected` frames, its first frame at `now_us`.
    pub fn new(expected: u32, now_us: i64) -> Self {
        Self {
            expected,
            inspected: 0,
            warned: false,
            verdict: PartVerdict::Open,
            deciding: None,
            last_frame_us: now_us,
        }
    }

    /// Adds a frame; returns the verdict when this frame decided the part.
    /// Frames after the decision change nothing.
    pub fn add(&mut self, capture: &str, frame: FrameVerdict, now_us: i64) -> Option<PartVerdict> {
        if self.verdict.is_decided() {
            return None;
        }
        self.last_frame_us = now_us;
        match frame {
            FrameVerdict::Failed | FrameVerdict::Pending => return None,
            FrameVerdict::Reject => {
                self.inspected += 1;
                self.verdict = PartVerdict::Reject;
                self.deciding = Some(capture.to_string());
                return Some(self.verdict);
            }
            FrameVerdict::Warn => self.warned = true,
            FrameVerdict::Accept => {}
        }
        self.inspected += 1;
        if self.inspected >= self.expected {
            self.verdict = if self.warned { PartVerdict::Warn } else { PartVerdict::Accept };
            return Some(self.verdict);
        }
        None
    }

    /// Marks an open part `incomplete` when `timeout_us` passed since its
    /// last frame; returns whether it did.
    pub fn expire(&mut self, now_us: i64, timeout_us: i64) -> bool {
        if self.verdict == PartVerdict::Open && now_us.saturating_sub(self.last_frame_us) >= timeout_us {
            self.verdict = PartVerdict::Incomplete;
            return true;
        }
        false
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use FrameVerdict::*;

    fn run(expected: u32, frames: &[FrameVerdict]) -> (PartState, Option<(usize, PartVerdict)>) {
        let mut p = PartState::new(expected, 0);
        let mut decided = None;
        for (i, f) in frames.iter().enumerate() {
            if let Some(v) = p.add(&format!("c{i}"), *f, i as i64)
                && decided.is_none()
            {
                decided = Some((i, v));
            }
        }
        (p, decided)
    }

    #[test]
    fn rejected_at_the_first_rejected_frame() {
        let (p, d) = run(60, &[Accept, Accept, Reject, Accept, Reject]);
        assert_eq!(d, Some((2, PartVerdict::Reject)));
        assert_eq!(p.deciding.as_deref(), Some("c2"));
        assert_eq!(p.inspected, 3, "frames after the decision are not inspected");
    }

    #[test]
    fn accepted_after_n_frames_warned_if_any_warned() {
        let (p, d) = run(60, &[Accept; 60]);
        assert_eq!((p.verdict, d), (PartVerdict::Accept, Some((59, PartVerdict::Accept))));
        let mut frames = vec![Accept; 60];
        frames[17] = Warn;
        let (p, d) = run(60, &frames);
        assert_eq!((p.verdict, d), (PartVerdict::Warn, Some((59, PartVerdict::Warn))));
        let (p, d) = run(60, &[Accept; 59]);
        assert_eq!((p.verdict, d), (PartVerdict::Open, None));
    }

    #[test]
    fn failed_frames_are_missing_and_time_out_to_incomplete() {
        let mut frames = vec![Accept; 60];
        frames[5] = Failed;
        let (mut p, d) = run(60, &frames);
        assert_eq!((p.verdict, p.inspected, d), (PartVerdict::Open, 59, None));
        assert!(!p.expire(59 + 999, 1000), "expired before its timeout");
        assert!(p.expire(59 + 1000, 1000));
        assert_eq!(p.verdict, PartVerdict::Incomplete);
        assert_eq!(p.add("late", Accept, 5000), None, "a decided part takes no more frames");
        let (mut done, _) = run(2, &[Accept, Accept]);
        assert!(!done.expire(i64::MAX, 1), "a decided part never expires");
    }

    #[test]
    fn pending_frames_neither_count_nor_go_missing() {
        let (p, d) = run(2, &[Pending, Accept, Pending, Pending, Accept]);
        assert_eq!((p.verdict, p.inspected, d), (PartVerdict::Accept, 2, Some((4, PartVerdict::Accept))));
        let (mut p, _) = run(3, &[Accept, Pending, Pending]);
        assert_eq!(
            (p.verdict, p.inspected, p.last_frame_us),
            (PartVerdict::Open, 1, 2),
            "a pending frame is a frame in time"
        );
        assert!(!p.expire(2 + 999, 1000));
    }

    #[test]
    fn names_round_trip() {
        for v in
            [PartVerdict::Open, PartVerdict::Accept, PartVerdict::Warn, PartVerdict::Reject, PartVerdict::Incomplete]
        {
            assert_eq!(PartVerdict::parse(v.as_str()), Some(v));
        }
        assert_eq!(PartVerdict::parse("maybe"), None);
    }
}
