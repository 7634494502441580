//! One node's `/diagnostics` report: a level, a message and key/value counters.

use rlshap_msgs::{DiagnosticArray, DiagnosticStatus, Header, KeyValue, Time};

/// Builds one node's `/diagnostics` status.
#[derive(Debug, Clone)]
pub struct Diag {
    pub node: String,
    level: u8,
    message: String,
    values: Vec<KeyValue>,
}

impl Diag {
    pub fn new(node: &str) -> Diag {
        Diag {
            node: node.to_string(),
            level: DiagnosticStatus::OK,
            message: "ok".into(),
            values: Vec::new(),
        }
    }

    /// Raises the level (never lowers it within one report) and sets the message.
    pub fn level(mut self, level: u8, message: impl Into<String>) -> Diag {
        if level >= self.level {
            self.level = level;
            self.message = message.into();
        }
        self
    }

    pub fn value(mut self, key: &str, value: impl ToString) -> Diag {
        self.values.push(KeyValue {
            key: key.to_string(),
            value: value.to_string(),
        });
        self
    }

    /// The report. It also carries the number of the DDS stack's WARN/ERROR messages so far
    /// (`dds_problems`) and the latest one not reported before (`dds_latest`, and the level
    /// WARN unless the report is already WARN or ERROR).
    pub fn build(mut self, stamp: Time) -> DiagnosticArray {
        let (problems, latest) = crate::logging::take_dds_problems();
        if problems > 0 {
            self = self.value("dds_problems", problems);
        }
        if let Some(msg) = latest {
            // A note of this report (e.g. a refused step) keeps its message.
            if self.level < DiagnosticStatus::WARN {
                self = self.level(DiagnosticStatus::WARN, format!("DDS: {msg}"));
            }
            self = self.value("dds_latest", msg);
        }
        DiagnosticArray {
            header: Header {
                stamp,
                frame_id: String::new(),
            },
            status: vec![DiagnosticStatus {
                level: self.level,
                name: self.node.clone(),
                message: self.message,
                hardware_id: "rlshap".into(),
                values: self.values,
            }],
        }
    }
}
