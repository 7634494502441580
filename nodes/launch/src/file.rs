use serde::Deserialize;
use std::collections::BTreeMap;

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum LaunchError {
    #[error("not a launch file: {0}")]
    Yaml(String),
    #[error("unknown launch argument '{0}' (declared: {1})")]
    UnknownArg(String, String),
    #[error("launch argument '{0}' has no default and was not given (pass {0}:=VALUE)")]
    MissingArg(String),
    #[error("executable #{index}: {message}")]
    Executable { index: usize, message: String },
    #[error("bad substitution '{0}': only $(var NAME) and $(env NAME) are supported")]
    Substitution(String),
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Root {
    launch: Vec<RawAction>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawAction {
    arg: Option<LaunchArg>,
    executable: Option<RawExecutable>,
}

/// `arg:` — a launch argument.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct LaunchArg {
    pub name: String,
    #[serde(default)]
    pub default: Option<String>,
    #[serde(default)]
    pub description: Option<String>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct EnvVar {
    name: String,
    value: String,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawExecutable {
    cmd: String,
    #[serde(default)]
    name: Option<String>,
    #[serde(default)]
    output: Option<String>,
    #[serde(default)]
    on_exit: Option<String>,
    #[serde(default)]
    sigterm_timeout: Option<String>,
    #[serde(default)]
    env: Vec<EnvVar>,
}

/// `executable:` — a process to run, after substitution.
#[derive(Debug, Clone, PartialEq)]
pub struct Executable {
    pub name: String,
    pub program: String,
    pub args: Vec<String>,
    pub env: Vec<(String, String)>,
    /// `on_exit: shutdown`: when it exits, the whole launch stops.
    pub shutdown_on_exit: bool,
    /// Seconds between SIGINT and SIGTERM when stopping it.
    pub sigterm_timeout: f64,
}

#[derive(Debug, Clone, PartialEq)]
pub enum Action {
    Arg(LaunchArg),
    Executable(Executable),
}

/// A parsed launch file with its arguments resolved.
#[derive(Debug, Clone, PartialEq)]
pub struct LaunchFile {
    pub args: Vec<LaunchArg>,
    pub executables: Vec<Executable>,
}

fn substitute(s: &str, vars: &BTreeMap<String, String>) -> Result<String, LaunchError> {
    let mut out = String::new();
    let mut rest = s;
    while let Some(start) = rest.find("$(") {
        out.push_str(&rest[..start]);
        let end = rest[start..]
            .find(')')
            .ok_or_else(|| LaunchError::Substitution(rest[start..].to_string()))?
            + start;
        let inner = rest[start + 2..end].trim();
        let mut parts = inner.split_whitespace();
        match (parts.next(), parts.next(), parts.next()) {
            (Some("var"), Some(name), None) => out.push_str(vars.get(name).ok_or_else(|| {
                LaunchError::UnknownArg(
                    name.to_string(),
                    vars.keys().cloned().collect::<Vec<_>>().join(", "),
                )
            })?),
            (Some("env"), Some(name), default) => match std::env::var(name) {
                Ok(v) => out.push_str(&v),
                Err(_) => out.push_str(default.unwrap_or("")),
            },
            _ => return Err(LaunchError::Substitution(rest[start..=end].to_string())),
        }
        rest = &rest[end + 1..];
    }
    out.push_str(rest);
    Ok(out)
}

/// Splits a command line on whitespace, honouring single and double quotes.
fn split_cmd(s: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut cur = String::new();
    let mut quote: Option<char> = None;
    let mut any = false;
    for c in s.chars() {
        match (quote, c) {
            (Some(q), c) if c == q => quote = None,
            (Some(_), c) => cur.push(c),
            (None, '"' | '\'') => {
                quote = Some(c);
                any = true;
            }
            (None, c) if c.is_whitespace() => {
                if !cur.is_empty() || any {
                    out.push(std::mem::take(&mut cur));
                    any = false;
                }
            }
            (None, c) => cur.push(c),
        }
    }
    if !cur.is_empty() || any {
        out.push(cur);
    }
    out
}

/// Parses a launch file; `overrides` are `name:=value` arguments as `ros2 launch` takes them.
pub fn parse(text: &str, overrides: &[(String, String)]) -> Result<LaunchFile, LaunchError> {
    let root: Root = serde_yaml::from_str(text).map_err(|e| LaunchError::Yaml(e.to_string()))?;
    let mut args = Vec::new();
    let mut raw_exes = Vec::new();
    for a in root.launch {
        match (a.arg, a.executable) {
            (Some(arg), None) => args.push(arg),
            (None, Some(e)) => raw_exes.push(e),
            _ => {
                return Err(LaunchError::Yaml(
                    "each launch entry must be exactly one of 'arg' or 'executable'".into(),
                ))
            }
        }
    }
    let declared = || {
        args.iter()
            .map(|a: &LaunchArg| a.name.clone())
            .collect::<Vec<_>>()
            .join(", ")
    };
    for (k, _) in overrides {
        if !args.iter().any(|a| &a.name == k) {
            return Err(LaunchError::UnknownArg(k.clone(), declared()));
        }
    }
    let mut vars = BTreeMap::new();
    for a in &args {
        let v = overrides
            .iter()
            .rev()
            .find(|(k, _)| k == &a.name)
            .map(|(_, v)| v.clone())
            .or_else(|| a.default.clone())
            .ok_or_else(|| LaunchError::MissingArg(a.name.clone()))?;
        vars.insert(a.name.clone(), v);
    }
    let mut executables = Vec::new();
    for (index, e) in raw_exes.into_iter().enumerate() {
        let bad = |message: String| LaunchError::Executable { index, message };
        let words = split_cmd(&substitute(&e.cmd, &vars)?);
        let (program, rest) = words
            .split_first()
            .ok_or_else(|| bad("empty 'cmd'".into()))?;
        let shutdown_on_exit = match e.on_exit.as_deref() {
            None => false,
            Some("shutdown") => true,
            Some(o) => {
                return Err(bad(format!(
                    "on_exit '{o}' is not supported (only 'shutdown')"
                )))
            }
        };
        let sigterm_timeout = match e.sigterm_timeout {
            None => 5.0,
            Some(s) => substitute(&s, &vars)?
                .parse::<f64>()
                .ok()
                .filter(|t| *t >= 0.0 && t.is_finite())
                .ok_or_else(|| bad(format!("sigterm_timeout '{s}' is not a number of seconds")))?,
        };
        if let Some(o) = e.output.as_deref() {
            if !["screen", "log", "both"].contains(&o) {
                return Err(bad(format!("output '{o}' must be screen, log or both")));
            }
        }
        let env = e
            .env
            .into_iter()
            .map(|v| Ok((v.name, substitute(&v.value, &vars)?)))
            .collect::<Result<Vec<_>, LaunchError>>()?;
        executables.push(Executable {
            name: e
                .name
                .map(|n| substitute(&n, &vars))
                .transpose()?
                .unwrap_or_else(|| program.clone()),
            program: program.clone(),
            args: rest.to_vec(),
            env,
            shutdown_on_exit,
            sigterm_timeout,
        });
    }
    if executables.is_empty() {
        return Err(LaunchError::Yaml(
            "the launch file starts no executable".into(),
        ));
    }
    Ok(LaunchFile { args, executables })
}

#[cfg(test)]
mod tests {
    use super::*;

    const FILE: &str = r#"
launch:
  - arg: {name: mode, default: lockstep}
  - arg: {name: model}
  - executable:
      cmd: sim_node --mode $(var mode) --name 'two words'
      name: sim
      output: screen
      on_exit: shutdown
      sigterm_timeout: "2.5"
      env: [{name: X, value: "$(var model)"}]
  - executable:
      cmd: policy_node --model $(var model)
"#;

    #[test]
    fn parses_args_substitutions_and_attributes() {
        let f = parse(FILE, &[("model".into(), "m.safetensors".into())]).unwrap();
        assert_eq!(f.executables.len(), 2);
        let sim = &f.executables[0];
        assert_eq!(
            (sim.name.as_str(), sim.program.as_str()),
            ("sim", "sim_node")
        );
        assert_eq!(sim.args, ["--mode", "lockstep", "--name", "two words"]);
        assert!(sim.shutdown_on_exit);
        assert_eq!(sim.sigterm_timeout, 2.5);
        assert_eq!(sim.env, [("X".to_string(), "m.safetensors".to_string())]);
        assert_eq!(f.executables[1].name, "policy_node");
        let f = parse(
            FILE,
            &[
                ("model".into(), "a".into()),
                ("mode".into(), "realtime".into()),
            ],
        )
        .unwrap();
        assert_eq!(f.executables[0].args[1], "realtime");
    }

    #[test]
    fn errors_are_clear() {
        assert_eq!(
            parse(FILE, &[]).unwrap_err(),
            LaunchError::MissingArg("model".into())
        );
        assert!(matches!(
            parse(FILE, &[("nope".into(), "1".into())]),
            Err(LaunchError::UnknownArg(..))
        ));
        assert!(matches!(
            parse("launch: [{executable: {cmd: x, bogus: 1}}]", &[]),
            Err(LaunchError::Yaml(_))
        ));
        assert!(matches!(
            parse("launch: [{executable: {cmd: 'x $(find y)'}}]", &[]),
            Err(LaunchError::Substitution(_))
        ));
        assert!(matches!(
            parse("launch: [{executable: {cmd: x, on_exit: restart}}]", &[]),
            Err(LaunchError::Executable { .. })
        ));
        assert!(matches!(
            parse("launch: []", &[]),
            Err(LaunchError::Yaml(_))
        ));
        assert!(matches!(
            parse("not: yaml: [", &[]),
            Err(LaunchError::Yaml(_))
        ));
    }
}
