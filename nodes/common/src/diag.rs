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

    pub fn build(self, stamp: Time) -> DiagnosticArray {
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
