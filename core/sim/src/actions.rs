//! Actions files: one action per line, for replaying a fixed policy.

use crate::ActionsError;

/// Parses an actions file: one action per line, blank lines and `#` comments ignored.
///
/// Every action must be a finite number; values outside [-1, 1] are allowed (the environment
/// clips them, as the original does).
pub fn parse_actions(text: &str) -> Result<Vec<f64>, ActionsError> {
    let mut out = Vec::new();
    for (i, raw) in text.lines().enumerate() {
        let line = raw.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let err = |message: String| ActionsError {
            line: i + 1,
            message,
        };
        let value: f64 = line
            .parse()
            .map_err(|_| err(format!("'{line}' is not a number")))?;
        if !value.is_finite() {
            return Err(err(format!("action '{line}' is not finite")));
        }
        out.push(value);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_numbers_comments_and_blank_lines() {
        let a = parse_actions("0.5\n\n# comment\n-1.5 # clipped later\n1e-3\n").unwrap();
        assert_eq!(a, vec![0.5, -1.5, 1e-3]);
    }

    #[test]
    fn rejects_non_numbers_and_non_finite_with_line() {
        let e = parse_actions("0.1\nabc\n").unwrap_err();
        assert_eq!(e.line, 2);
        assert!(e.message.contains("abc"));
        assert_eq!(parse_actions("0\nNaN").unwrap_err().line, 2);
        assert_eq!(parse_actions("inf").unwrap_err().line, 1);
        assert_eq!(parse_actions("1\n2\n-infinity\n").unwrap_err().line, 3);
    }
}
