//! The station's counters and latency histogram, written in Prometheus'
//! text format for `GET /metrics`: captures by outcome (stored ok, stored
//! failed, duplicates, and each refusal reason), the queue depth, and the
//! end-to-end latency from submission to commit, and the MQTT publisher's
//! counters (published, dropped, reconnections, connection errors).

use std::collections::BTreeMap;
use std::fmt::Write;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

/// Upper bounds of the latency histogram's buckets (seconds).
pub const LATENCY_BUCKETS_S: [f64; 12] = [0.001, 0.002, 0.005, 0.01, 0.02, 0.03, 0.05, 0.1, 0.2, 0.5, 1.0, 5.0];

/// Counters, shared by the workers and the listeners.
#[derive(Debug, Default)]
pub struct Metrics {
    outcomes: Mutex<BTreeMap<&'static str, u64>>,
    buckets: [AtomicU64; LATENCY_BUCKETS_S.len()],
    count: AtomicU64,
    sum_us: AtomicU64,
    mqtt: Arc<crate::mqtt::MqttCounters>,
}

impl Metrics {
    /// Counts one capture's outcome (`ok`, `failed`, `duplicate`, or a refusal reason).
    pub fn count(&self, outcome: &'static str) {
        let mut m = self.outcomes.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
        *m.entry(outcome).or_insert(0) += 1;
    }

    /// The count of one outcome.
    pub fn outcome(&self, outcome: &str) -> u64 {
        let m = self.outcomes.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
        m.get(outcome).copied().unwrap_or(0)
    }

    /// The MQTT publisher's counters (shared with it).
    pub fn mqtt(&self) -> Arc<crate::mqtt::MqttCounters> {
        Arc::clone(&self.mqtt)
    }

    /// Records one end-to-end latency.
    pub fn observe(&self, latency: std::time::Duration) {
        let s = latency.as_secs_f64();
        for (b, le) in self.buckets.iter().zip(LATENCY_BUCKETS_S) {
            if s <= le {
                b.fetch_add(1, Ordering::Relaxed);
            }
        }
        self.count.fetch_add(1, Ordering::Relaxed);
        self.sum_us.fetch_add(latency.as_micros() as u64, Ordering::Relaxed);
    }

    /// The Prometheus text exposition, with the queue depth given.
    pub fn render(&self, station: &str, queue_depth: usize) -> String {
        let mut out = String::new();
        let label = station.replace(['\\', '"', '\n'], "_");
        let _ = writeln!(out, "# HELP weldsight_captures_total Captures by outcome.");
        let _ = writeln!(out, "# TYPE weldsight_captures_total counter");
        let outcomes = self.outcomes.lock().unwrap_or_else(std::sync::PoisonError::into_inner).clone();
        for (k, v) in &outcomes {
            let _ = writeln!(out, "weldsight_captures_total{{station=\"{label}\",outcome=\"{k}\"}} {v}");
        }
        let _ = writeln!(out, "# HELP weldsight_queue_depth Captures waiting for a worker.");
        let _ = writeln!(out, "# TYPE weldsight_queue_depth gauge");
        let _ = writeln!(out, "weldsight_queue_depth{{station=\"{label}\"}} {queue_depth}");
        let _ = writeln!(out, "# HELP weldsight_latency_seconds Submission to commit.");
        let _ = writeln!(out, "# TYPE weldsight_latency_seconds histogram");
        for (b, le) in self.buckets.iter().zip(LATENCY_BUCKETS_S) {
            let n = b.load(Ordering::Relaxed);
            let _ = writeln!(out, "weldsight_latency_seconds_bucket{{station=\"{label}\",le=\"{le}\"}} {n}");
        }
        let count = self.count.load(Ordering::Relaxed);
        let _ = writeln!(out, "weldsight_latency_seconds_bucket{{station=\"{label}\",le=\"+Inf\"}} {count}");
        let sum = self.sum_us.load(Ordering::Relaxed) as f64 / 1e6;
        let _ = writeln!(out, "weldsight_latency_seconds_sum{{station=\"{label}\"}} {sum}");
        let _ = writeln!(out, "weldsight_latency_seconds_count{{station=\"{label}\"}} {count}");
        let m = &self.mqtt;
        for (name, kind, help, v) in [
            ("mqtt_published_total", "counter", "MQTT messages the broker acknowledged.", &m.published),
            ("mqtt_dropped_total", "counter", "MQTT messages dropped, the outbox full.", &m.dropped),
            ("mqtt_reconnects_total", "counter", "MQTT connections after the first.", &m.reconnects),
            ("mqtt_connection_errors_total", "counter", "MQTT connections failed or lost.", &m.connection_errors),
            ("mqtt_resent_total", "counter", "MQTT messages sent again after a reconnection.", &m.resent),
            ("mqtt_connected", "gauge", "1 while connected to the MQTT broker.", &m.connected),
            ("mqtt_queued", "gauge", "MQTT messages waiting for the broker.", &m.queued),
        ] {
            let _ = writeln!(out, "# HELP weldsight_{name} {help}");
            let _ = writeln!(out, "# TYPE weldsight_{name} {kind}");
            let _ = writeln!(out, "weldsight_{name}{{station=\"{label}\"}} {}", v.load(Ordering::Relaxed));
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    #[test]
    fn buckets_are_cumulative_and_outcomes_counted() {
        let m = Metrics::default();
        m.observe(Duration::from_micros(1500));
        m.observe(Duration::from_millis(40));
        m.observe(Duration::from_secs(9));
        m.count("ok");
        m.count("ok");
        m.count("corrupt");
        let t = m.render("cell", 3);
        assert!(t.contains("weldsight_captures_total{station=\"cell\",outcome=\"ok\"} 2"), "{t}");
        assert!(t.contains("outcome=\"corrupt\"} 1"));
        assert!(t.contains("weldsight_queue_depth{station=\"cell\"} 3"));
        assert!(t.contains("le=\"0.001\"} 0"));
        assert!(t.contains("le=\"0.002\"} 1"));
        assert!(t.contains("le=\"0.05\"} 2"));
        assert!(t.contains("le=\"5\"} 2"));
        assert!(t.contains("le=\"+Inf\"} 3"));
        assert!(t.contains("weldsight_latency_seconds_count{station=\"cell\"} 3"));
        m.mqtt().reconnects.fetch_add(2, Ordering::Relaxed);
        let t = m.render("cell", 0);
        assert!(t.contains("weldsight_mqtt_reconnects_total{station=\"cell\"} 2"), "{t}");
        assert!(t.contains("weldsight_mqtt_connected{station=\"cell\"} 0"), "{t}");
    }
}
