//! Launch files: Jazzy's `launch_yaml` frontend for the entities rlshap uses (`arg`,
//! `executable`), with its typing rules, its substitutions and its command-line splitting, so
//! that one file means the same processes under `ros2 launch` and `rlshap launch`. Everything is
//! checked and evaluated before anything starts; every error names a line and column.
//!
//! Ranges rlshap adds on top of Jazzy's rules (Jazzy only checks `>= 0`): `sigterm_timeout`
//! and `sigkill_timeout` are finite and within [0, 3600] s.

use crate::subst::{eval, parse_template, split_cmdline, Context, Frag};
use crate::yaml::{load, Node, Pos, Value};
use std::collections::BTreeMap;

/// The largest `sigterm_timeout`/`sigkill_timeout` accepted, in seconds.
pub const MAX_TIMEOUT_S: f64 = 3600.0;
/// Jazzy's defaults when the attributes are absent.
pub const DEFAULT_SIGTERM_TIMEOUT_S: f64 = 5.0;
pub const DEFAULT_SIGKILL_TIMEOUT_S: f64 = 5.0;

/// A problem with a launch file or its arguments.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LaunchError {
    /// At a place in the file.
    #[error("{pos}: {message}")]
    At { pos: Pos, message: String },
    /// With the `name:=value` arguments.
    #[error("{0}")]
    Args(String),
}

fn at(pos: Pos, message: impl Into<String>) -> LaunchError {
    LaunchError::At {
        pos,
        message: message.into(),
    }
}

/// `arg:` — a launch argument.
#[derive(Debug, Clone, PartialEq)]
pub struct LaunchArg {
    pub name: String,
    pub default: Option<String>,
    pub description: Option<String>,
    pub choices: Vec<String>,
    /// Its value in this launch.
    pub value: String,
}

/// `executable:` — a process to run, after substitution.
#[derive(Debug, Clone, PartialEq)]
pub struct Executable {
    pub name: String,
    pub program: String,
    pub args: Vec<String>,
    pub env: Vec<(String, String)>,
    pub cwd: Option<String>,
    /// `on_exit: shutdown`: when it exits, the whole launch stops.
    pub shutdown_on_exit: bool,
    /// Seconds between SIGINT and SIGTERM when stopping it.
    pub sigterm_timeout: f64,
    /// Seconds between SIGTERM and SIGKILL.
    pub sigkill_timeout: f64,
}

impl Executable {
    /// The command line, each word quoted for a POSIX shell as Python's `shlex.quote` does.
    pub fn command_line(&self) -> String {
        std::iter::once(&self.program)
            .chain(&self.args)
            .map(|w| shell_quote(w))
            .collect::<Vec<_>>()
            .join(" ")
    }
}

/// Python's `shlex.quote`.
pub fn shell_quote(s: &str) -> String {
    if s.is_empty() {
        return "''".into();
    }
    if s.chars()
        .all(|c| c.is_ascii_alphanumeric() || "@%+=:,./-_".contains(c))
    {
        return s.to_string();
    }
    format!("'{}'", s.replace('\'', "'\"'\"'"))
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

/// Entities Jazzy knows that rlshap launch does not run.
const OTHER_ENTITIES: &[&str] = &[
    "let",
    "group",
    "include",
    "set_env",
    "unset_env",
    "append_env",
    "node",
    "push_ros_namespace",
    "set_parameter",
    "set_remap",
    "composable_node",
    "node_container",
    "load_composable_node",
    "timer",
    "log",
    "shutdown",
    "reset",
];

struct Entity<'a> {
    kind: &'static str,
    node: &'a Node,
    read: Vec<&'static str>,
}

impl<'a> Entity<'a> {
    fn new(kind: &'static str, node: &'a Node) -> Result<Self, LaunchError> {
        if !matches!(node.value, Value::Map(_)) {
            return Err(at(
                node.pos,
                format!(
                    "'{kind}' must be a mapping of attributes, got {}",
                    node.value.type_name()
                ),
            ));
        }
        Ok(Entity {
            kind,
            node,
            read: Vec::new(),
        })
    }

    fn raw(&mut self, name: &'static str) -> Option<&'a Node> {
        self.read.push(name);
        self.node.get(name)
    }

    /// A string attribute, parsed into a template (launch_yaml: only `str` is accepted).
    fn template(
        &mut self,
        name: &'static str,
    ) -> Result<Option<(Vec<Frag>, &'a Node)>, LaunchError> {
        let Some(n) = self.raw(name) else {
            return Ok(None);
        };
        let Value::Str(s) = &n.value else {
            return Err(at(
                n.pos,
                format!(
                    "attribute '{name}' of '{}' must be a string, got {} (quote it: \"…\")",
                    self.kind,
                    n.value.type_name()
                ),
            ));
        };
        let t = parse_template(s).map_err(|e| at(n.pos_at(e.offset), e.message))?;
        Ok(Some((t, n)))
    }

    fn text(&mut self, name: &'static str) -> Result<Option<(String, &'a Node)>, LaunchError> {
        let Some(n) = self.raw(name) else {
            return Ok(None);
        };
        match &n.value {
            Value::Str(s) => Ok(Some((crate::subst::unescape(s), n))),
            v => Err(at(
                n.pos,
                format!(
                    "attribute '{name}' of '{}' must be a string, got {} (quote it: \"…\")",
                    self.kind,
                    v.type_name()
                ),
            )),
        }
    }

    /// A duration in seconds: a YAML float (as Jazzy requires), finite, in [0, MAX_TIMEOUT_S].
    fn seconds(&mut self, name: &'static str) -> Result<Option<f64>, LaunchError> {
        let Some(n) = self.raw(name) else {
            return Ok(None);
        };
        let v = match &n.value {
            Value::Float(v) => *v,
            Value::Int(s) => {
                return Err(at(
                    n.pos,
                    format!("'{name}' must be a float such as {s}.0: Jazzy's launch rejects an int here"),
                ))
            }
            Value::Str(s) => {
                return Err(at(
                    n.pos,
                    format!("'{name}' must be a plain float such as 10.0, not the string '{s}' (Jazzy's launch fails on a string here; note that YAML 1.1 reads 1e20 as a string: write 1.0e+20)"),
                ))
            }
            v => {
                return Err(at(
                    n.pos,
                    format!("'{name}' must be a float (seconds), got {}", v.type_name()),
                ))
            }
        };
        if !(v.is_finite() && (0.0..=MAX_TIMEOUT_S).contains(&v)) {
            return Err(at(
                n.pos,
                format!("'{name}' is {v} s: it must be a finite number of seconds within [0, {MAX_TIMEOUT_S}]"),
            ));
        }
        Ok(Some(v))
    }

    fn finish(&self, supported_elsewhere: &[&str]) -> Result<(), LaunchError> {
        if let Value::Map(entries) = &self.node.value {
            for (k, _) in entries {
                let key = match &k.value {
                    Value::Str(s) => s.clone(),
                    v => format!("{v:?}"),
                };
                if !self.read.iter().any(|r| *r == key) {
                    let msg = if supported_elsewhere.contains(&key.as_str()) {
                        format!("attribute '{key}' of '{}' is valid for ROS 2 launch but not supported by rlshap launch", self.kind)
                    } else {
                        format!("unknown attribute '{key}' of '{}'", self.kind)
                    };
                    return Err(at(k.pos, msg));
                }
            }
        }
        Ok(())
    }
}

struct Eval<'a> {
    vars: BTreeMap<String, String>,
    env: &'a dyn Fn(&str) -> Option<String>,
}

impl Eval<'_> {
    fn eval(&self, t: &[Frag], n: &Node) -> Result<String, LaunchError> {
        let cx = Context {
            vars: &self.vars,
            env: self.env,
        };
        eval(t, &cx).map_err(|e| at(n.pos_at(e.offset), e.message))
    }

    /// `if:` / `unless:` — whether the entity is active.
    fn condition(&self, e: &mut Entity) -> Result<bool, LaunchError> {
        let cond_if = e.template("if")?;
        let cond_unless = e.template("unless")?;
        let (t, n, want) = match (cond_if, cond_unless) {
            (Some(_), Some((_, n))) => {
                return Err(at(n.pos, "'if' and 'unless' cannot be used together"))
            }
            (Some((t, n)), None) => (t, n, true),
            (None, Some((t, n))) => (t, n, false),
            (None, None) => return Ok(true),
        };
        let v = self.eval(&t, n)?;
        match v.trim().to_lowercase().as_str() {
            "true" | "1" => Ok(want),
            "false" | "0" => Ok(!want),
            _ => Err(at(
                n.pos,
                format!("condition '{v}' must be true, false, 1 or 0"),
            )),
        }
    }
}

/// Parses a launch file; `overrides` are `name:=value` arguments as `ros2 launch` takes them.
pub fn parse(text: &str, overrides: &[(String, String)]) -> Result<LaunchFile, LaunchError> {
    let env = |n: &str| std::env::var(n).ok();
    parse_with_env(text, overrides, &env)
}

/// [`parse`] with the environment given (tests).
pub fn parse_with_env(
    text: &str,
    overrides: &[(String, String)],
    env: &dyn Fn(&str) -> Option<String>,
) -> Result<LaunchFile, LaunchError> {
    let root = load(text).map_err(|e| at(e.pos, e.message))?;
    let Value::Map(top) = &root.value else {
        return Err(at(
            root.pos,
            "a launch file is a mapping with one key, 'launch'",
        ));
    };
    if top.len() != 1 {
        return Err(at(
            root.pos,
            "a launch file has exactly one root key, 'launch'",
        ));
    }
    let (k, launch) = &top[0];
    if k.value != Value::Str("launch".into()) {
        return Err(at(k.pos, "the root key must be 'launch'"));
    }
    let children: &[Node] = match &launch.value {
        Value::Seq(items) => items,
        _ => {
            return Err(at(
                launch.pos,
                "'launch' must be a list of entities (- arg: …, - executable: …)",
            ))
        }
    };
    let mut ev = Eval {
        vars: BTreeMap::new(),
        env,
    };
    // `ros2 launch` sets the command-line arguments before the file runs.
    for (k, v) in overrides {
        ev.vars.insert(k.clone(), v.clone());
    }
    let mut args: Vec<LaunchArg> = Vec::new();
    let mut executables = Vec::new();
    for child in children {
        let entries = match &child.value {
            Value::Map(m) if m.len() == 1 => m,
            _ => {
                return Err(at(
                    child.pos,
                    "each entity is a mapping with one key, its type (arg or executable)",
                ))
            }
        };
        let (kind, body) = (&entries[0].0, &entries[0].1);
        let kind_name = match &kind.value {
            Value::Str(s) => s.as_str(),
            _ => "",
        };
        match kind_name {
            "arg" => {
                let a = parse_arg(body, &mut ev, overrides)?;
                if let Some(a) = a {
                    args.push(a);
                }
            }
            "executable" => {
                if let Some(x) = parse_executable(body, &ev)? {
                    executables.push(x);
                }
            }
            other if OTHER_ENTITIES.contains(&other) => {
                return Err(at(
                    kind.pos,
                    format!("entity '{other}' is valid for ROS 2 launch but not supported by rlshap launch (supported: arg, executable)"),
                ))
            }
            other => return Err(at(kind.pos, format!("unknown entity '{other}'"))),
        }
    }
    for (k, _) in overrides {
        if !args.iter().any(|a| &a.name == k) {
            return Err(LaunchError::Args(format!(
                "unknown launch argument '{k}' (declared: {})",
                args.iter()
                    .map(|a| a.name.as_str())
                    .collect::<Vec<_>>()
                    .join(", ")
            )));
        }
    }
    if executables.is_empty() {
        return Err(at(launch.pos, "the launch file starts no executable"));
    }
    Ok(LaunchFile { args, executables })
}

fn parse_arg(
    body: &Node,
    ev: &mut Eval,
    overrides: &[(String, String)],
) -> Result<Option<LaunchArg>, LaunchError> {
    let mut e = Entity::new("arg", body)?;
    let active = ev.condition(&mut e)?;
    let (name, name_node) = e
        .text("name")?
        .ok_or_else(|| at(body.pos, "'arg' needs a 'name'"))?;
    let default = e.template("default")?;
    let description = e.text("description")?.map(|(d, _)| d);
    let mut choices = Vec::new();
    if let Some(c) = e.raw("choice") {
        let Value::Seq(items) = &c.value else {
            return Err(at(c.pos, "'choice' must be a list of {value: …}"));
        };
        for item in items {
            let mut ce = Entity::new("choice", item)?;
            let (v, _) = ce
                .text("value")?
                .ok_or_else(|| at(item.pos, "a choice needs a 'value'"))?;
            ce.finish(&[])?;
            choices.push(v);
        }
    }
    e.finish(&[])?;
    if !active {
        return Ok(None);
    }
    let value = match overrides.iter().rev().find(|(k, _)| *k == name) {
        Some((_, v)) => v.clone(),
        None => match ev.vars.get(&name) {
            Some(v) => v.clone(),
            None => match &default {
                Some((t, n)) => ev.eval(t, n)?,
                None => {
                    return Err(LaunchError::Args(format!(
                        "launch argument '{name}' has no default and was not given (pass {name}:=VALUE)"
                    )))
                }
            },
        },
    };
    if !choices.is_empty() && !choices.contains(&value) {
        return Err(at(
            name_node.pos,
            format!(
                "launch argument '{name}' is '{value}': it must be one of {}",
                choices.join(", ")
            ),
        ));
    }
    ev.vars.insert(name.clone(), value.clone());
    Ok(Some(LaunchArg {
        name,
        default: default.map(|(t, n)| ev.eval(&t, n)).transpose()?,
        description,
        choices,
        value,
    }))
}

fn parse_executable(body: &Node, ev: &Eval) -> Result<Option<Executable>, LaunchError> {
    let mut e = Entity::new("executable", body)?;
    let active = ev.condition(&mut e)?;
    let (cmd, cmd_node) = e
        .template("cmd")?
        .ok_or_else(|| at(body.pos, "'executable' needs a 'cmd'"))?;
    let words = split_cmdline(cmd).map_err(|x| at(cmd_node.pos_at(x.offset), x.message))?;
    let name = e.template("name")?;
    let output = e.template("output")?;
    let cwd = e.template("cwd")?;
    let on_exit = e.text("on_exit")?;
    let sigterm_timeout = e.seconds("sigterm_timeout")?;
    let sigkill_timeout = e.seconds("sigkill_timeout")?;
    let mut env = Vec::new();
    if let Some(list) = e.raw("env") {
        let Value::Seq(items) = &list.value else {
            return Err(at(list.pos, "'env' must be a list of {name: …, value: …}"));
        };
        for item in items {
            let mut ee = Entity::new("env", item)?;
            let (n, nn) = ee
                .template("name")?
                .ok_or_else(|| at(item.pos, "an env entry needs a 'name'"))?;
            let (v, vn) = ee
                .template("value")?
                .ok_or_else(|| at(item.pos, "an env entry needs a 'value'"))?;
            ee.finish(&[])?;
            env.push((n, nn, v, vn));
        }
    }
    e.finish(&[
        "launch-prefix",
        "respawn",
        "respawn_max_retries",
        "respawn_delay",
        "shell",
        "emulate_tty",
    ])?;
    let shutdown_on_exit = match &on_exit {
        None => false,
        Some((s, _)) if s == "shutdown" => true,
        Some((s, n)) => {
            return Err(at(
                n.pos,
                format!("on_exit '{s}' is not supported (only 'shutdown', as in Jazzy's launch)"),
            ))
        }
    };
    if !active {
        return Ok(None);
    }
    let mut argv = Vec::new();
    for w in &words {
        argv.push(ev.eval(w, cmd_node)?);
    }
    let Some((program, rest)) = argv.split_first() else {
        return Err(at(cmd_node.pos, "empty 'cmd'"));
    };
    if program.is_empty() {
        return Err(at(cmd_node.pos, "the program of 'cmd' is empty"));
    }
    if let Some((t, n)) = &output {
        let o = ev.eval(t, n)?;
        if !["screen", "log", "both"].contains(&o.as_str()) {
            return Err(at(
                n.pos,
                format!("output '{o}' must be screen, log or both"),
            ));
        }
    }
    let env = env
        .iter()
        .map(|(n, nn, v, vn)| Ok((ev.eval(n, nn)?, ev.eval(v, vn)?)))
        .collect::<Result<Vec<_>, LaunchError>>()?;
    Ok(Some(Executable {
        name: match &name {
            Some((t, n)) => ev.eval(t, n)?,
            None => program.rsplit('/').next().unwrap_or(program).to_string(),
        },
        program: program.clone(),
        args: rest.to_vec(),
        env,
        cwd: cwd.map(|(t, n)| ev.eval(&t, n)).transpose()?,
        shutdown_on_exit,
        sigterm_timeout: sigterm_timeout.unwrap_or(DEFAULT_SIGTERM_TIMEOUT_S),
        sigkill_timeout: sigkill_timeout.unwrap_or(DEFAULT_SIGKILL_TIMEOUT_S),
    }))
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
      sigterm_timeout: 2.5
      env: [{name: X, value: "$(var model)"}]
  - executable:
      cmd: policy_node --model $(var model)
"#;

    fn o(k: &str, v: &str) -> (String, String) {
        (k.into(), v.into())
    }

    #[test]
    fn parses_args_substitutions_and_attributes() {
        let f = parse(FILE, &[o("model", "m.safetensors")]).unwrap();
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
        assert_eq!(
            f.executables[0].command_line(),
            "sim_node --mode lockstep --name 'two words'"
        );
        let f = parse(FILE, &[o("model", ""), o("mode", "realtime")]).unwrap();
        assert_eq!(f.executables[0].args[1], "realtime");
        assert_eq!(f.executables[1].args, ["--model", ""]);
        assert_eq!(f.executables[1].command_line(), "policy_node --model ''");
    }

    fn err(text: &str) -> String {
        parse(text, &[]).unwrap_err().to_string()
    }

    #[test]
    fn errors_name_the_place() {
        assert!(parse(FILE, &[])
            .unwrap_err()
            .to_string()
            .contains("no default"));
        assert!(parse(FILE, &[o("model", "m"), o("nope", "1")])
            .unwrap_err()
            .to_string()
            .contains("unknown launch argument"));
        assert!(
            err("launch: [{executable: {cmd: x, bogus: 1}}]").contains("unknown attribute 'bogus'")
        );
        assert!(err("launch: [{executable: {cmd: x, respawn: 'true'}}]")
            .contains("not supported by rlshap"));
        assert!(err("launch: [{executable: {cmd: 'x $(find-exec y)'}}]").contains("not supported"));
        assert!(err("launch: [{executable: {cmd: x, on_exit: restart}}]").contains("on_exit"));
        assert!(err("launch: []").contains("no executable"));
        assert!(err("not: yaml: [").contains("line 1"));
        // The quote is character 12 of the cmd value, which starts at column 12 of line 3.
        let e = err("launch:\n  - executable:\n      cmd: a --out '$(var x)'\n");
        assert!(
            e.starts_with("line 3, column 20: no closing quotation"),
            "{e}"
        );
    }

    #[test]
    fn durations_are_typed_and_bounded() {
        let t = |v: &str| {
            parse(
                &format!("launch: [{{executable: {{cmd: x, sigterm_timeout: {v}}}}}]"),
                &[],
            )
        };
        assert_eq!(t("10.0").unwrap().executables[0].sigterm_timeout, 10.0);
        for bad in [
            "10", "'10'", "1e20", "1.0e+20", ".inf", ".nan", "-1.0", "3600.5",
        ] {
            let e = t(bad).unwrap_err().to_string();
            assert!(e.contains("sigterm_timeout"), "{bad}: {e}");
        }
        assert!(t("3600.0").is_ok());
        let e = parse(
            "launch: [{executable: {cmd: x, sigkill_timeout: 1.0e+20}}]",
            &[],
        )
        .unwrap_err();
        assert!(e.to_string().contains("within [0, 3600]"), "{e}");
    }

    #[test]
    fn string_attributes_must_be_strings() {
        assert!(
            err("launch: [{arg: {name: n, default: 1}}, {executable: {cmd: x}}]")
                .contains("must be a string, got int")
        );
        assert!(
            err("launch: [{arg: {name: n, default: on}}, {executable: {cmd: x}}]")
                .contains("got bool")
        );
        assert!(parse(
            "launch: [{arg: {name: n, default: '1'}}, {executable: {cmd: x $(var n)}}]",
            &[]
        )
        .is_ok());
    }

    #[test]
    fn conditions_and_choices() {
        let text = "launch:\n  - arg: {name: rec, default: 'true', choice: [{value: 'true'}, {value: 'false'}]}\n  - executable: {cmd: a, if: $(var rec)}\n  - executable: {cmd: b, unless: $(var rec)}\n";
        let names = |ov: &[(String, String)]| {
            parse(text, ov)
                .unwrap()
                .executables
                .iter()
                .map(|e| e.name.clone())
                .collect::<Vec<_>>()
        };
        assert_eq!(names(&[]), ["a"]);
        assert_eq!(names(&[o("rec", "false")]), ["b"]);
        assert!(parse(text, &[o("rec", "maybe")])
            .unwrap_err()
            .to_string()
            .contains("one of"));
    }
}
