//! The suite's topic names under one namespace.

/// A `--namespace` that is not an absolute, valid ROS name.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum NamespaceError {
    #[error("namespace '{0}' must be absolute (start with '/')")]
    Relative(String),
    #[error("namespace '{0}' is not a valid ROS name")]
    Invalid(String),
}

/// The suite's topic names under one namespace (default `/longicontrol`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Topics {
    pub state: String,
    pub preview: String,
    pub command: String,
    pub explanation: String,
    pub monitor_event: String,
    pub clock: String,
    pub diagnostics: String,
}

impl Topics {
    pub const DEFAULT_NAMESPACE: &'static str = "/longicontrol";

    /// Topic names under `namespace` (absolute, e.g. `/longicontrol`); `/clock` and
    /// `/diagnostics` stay global, as ROS tools expect.
    pub fn new(namespace: &str) -> Result<Topics, NamespaceError> {
        let ns = namespace.trim_end_matches('/');
        if !ns.starts_with('/') && !ns.is_empty() {
            return Err(NamespaceError::Relative(namespace.to_string()));
        }
        let valid = ns.split('/').skip(1).all(|p| {
            !p.is_empty()
                && p.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
                && !p.starts_with(|c: char| c.is_ascii_digit())
        });
        if !valid {
            return Err(NamespaceError::Invalid(namespace.to_string()));
        }
        Ok(Topics {
            state: format!("{ns}/vehicle_state"),
            preview: format!("{ns}/speed_limit_preview"),
            command: format!("{ns}/acceleration_command"),
            explanation: format!("{ns}/explanation"),
            monitor_event: format!("{ns}/monitor_event"),
            clock: "/clock".into(),
            diagnostics: "/diagnostics".into(),
        })
    }

    /// Every topic of the suite.
    pub fn all(&self) -> [&str; 7] {
        [
            &self.state,
            &self.preview,
            &self.command,
            &self.explanation,
            &self.monitor_event,
            &self.clock,
            &self.diagnostics,
        ]
    }
}

impl Default for Topics {
    fn default() -> Self {
        Topics {
            state: "/longicontrol/vehicle_state".into(),
            preview: "/longicontrol/speed_limit_preview".into(),
            command: "/longicontrol/acceleration_command".into(),
            explanation: "/longicontrol/explanation".into(),
            monitor_event: "/longicontrol/monitor_event".into(),
            clock: "/clock".into(),
            diagnostics: "/diagnostics".into(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names() {
        assert_eq!(Topics::new("/longicontrol").unwrap(), Topics::default());
        assert_eq!(Topics::new("/car1/").unwrap().state, "/car1/vehicle_state");
        assert!(Topics::new("relative").is_err());
        assert!(Topics::new("/bad name").is_err());
    }
}
