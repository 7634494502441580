//! Running a parsed launch file: start in order, watch, stop in reverse order.

use crate::file::{Executable, LaunchFile};
use anyhow::{Context, Result};
use nix::sys::signal::{kill, Signal};
use nix::unistd::Pid;
use std::io::{BufRead, BufReader, Write};
use std::os::unix::process::CommandExt;
use std::path::PathBuf;
use std::process::{Child, ChildStdin, Command, ExitStatus, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// How to run a launch file.
#[derive(Debug, Clone, Default)]
pub struct RunOptions {
    /// Folders searched for executables before `PATH` (e.g. the folder of `rlshap` itself).
    pub bin_dirs: Vec<PathBuf>,
    /// Extra environment for every process.
    pub env: Vec<(String, String)>,
    /// Set to stop the launch (Ctrl-C).
    pub stop: Arc<AtomicBool>,
    /// The guard command (see [`crate::guard`]), e.g. `rlshap launch-guard`. Without one the
    /// children still get their own process group, but nothing stops them if the launcher is
    /// killed.
    pub guard: Option<(PathBuf, Vec<String>)>,
}

/// How each process ended.
#[derive(Debug, Clone)]
pub struct RunReport {
    /// `(name, exit code)`; `None` when it was ended by a signal.
    pub exits: Vec<(String, Option<i32>)>,
    /// A process failed (non-zero exit, or it could not be stopped with SIGINT).
    pub failed: bool,
}

struct Proc {
    exe: Executable,
    child: Child,
    status: Option<ExitStatus>,
    forced: bool,
}

fn resolve(program: &str, dirs: &[PathBuf]) -> PathBuf {
    if program.contains('/') {
        return PathBuf::from(program);
    }
    dirs.iter()
        .map(|d| d.join(program))
        .find(|p| p.is_file())
        .unwrap_or_else(|| PathBuf::from(program))
}

fn pipe_lines<R: std::io::Read + Send + 'static>(name: String, stream: R, to_stderr: bool) {
    std::thread::spawn(move || {
        for line in BufReader::new(stream).lines() {
            let Ok(line) = line else { break };
            if to_stderr {
                let _ = writeln!(std::io::stderr().lock(), "[{name}] {line}");
            } else {
                let _ = writeln!(std::io::stdout().lock(), "[{name}] {line}");
            }
        }
    });
}

fn signal(p: &Proc, sig: Signal) {
    if let Ok(pid) = i32::try_from(p.child.id()) {
        let _ = kill(Pid::from_raw(pid), sig);
    }
}

struct Guard {
    child: Child,
    stdin: Option<ChildStdin>,
    pgid: i32,
}

fn start_guard(g: &(PathBuf, Vec<String>), file: &LaunchFile) -> Result<Guard> {
    let mut child = Command::new(&g.0)
        .args(&g.1)
        .stdin(Stdio::piped())
        .stdout(Stdio::null())
        .process_group(0)
        .spawn()
        .with_context(|| format!("starting the launch guard ({})", g.0.display()))?;
    let pgid = i32::try_from(child.id()).context("guard pid")?;
    let mut stdin = child.stdin.take().context("the guard's stdin")?;
    let max = |f: fn(&Executable) -> f64| file.executables.iter().map(f).fold(0.0f64, f64::max);
    writeln!(
        stdin,
        "grace {}\nkill {}",
        max(|e| e.sigterm_timeout),
        max(|e| e.sigkill_timeout)
    )
    .context("writing to the launch guard")?;
    Ok(Guard {
        child,
        stdin: Some(stdin),
        pgid,
    })
}

/// Starts every executable in order, prefixes their output with `[name]`, and stops them all
/// (SIGINT in reverse start order, then SIGTERM and SIGKILL after their timeouts) when one with
/// `on_exit: shutdown` exits, when any fails, or when `stop` is set.
pub fn run(file: &LaunchFile, opts: &RunOptions) -> Result<RunReport> {
    let mut guard = opts
        .guard
        .as_ref()
        .map(|g| start_guard(g, file))
        .transpose()?;
    let mut procs: Vec<Proc> = Vec::new();
    let mut failed = false;
    for exe in &file.executables {
        let path = resolve(&exe.program, &opts.bin_dirs);
        let mut cmd = Command::new(&path);
        cmd.args(&exe.args)
            .envs(opts.env.iter().cloned())
            .envs(exe.env.iter().cloned())
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            // Born into the guard's group (or a group of its own): the terminal's Ctrl-C goes to
            // the launcher only, which stops the children in order.
            .process_group(guard.as_ref().map_or(0, |g| g.pgid));
        if let Some(d) = &exe.cwd {
            cmd.current_dir(d);
        }
        let spawned = cmd
            .spawn()
            .with_context(|| format!("starting {} ({})", exe.name, path.display()));
        let mut child = match spawned {
            Ok(c) => c,
            Err(e) => {
                // Stop what was already started before reporting.
                failed = true;
                eprintln!("[launch] {e:#}");
                break;
            }
        };
        if let Some(out) = child.stdout.take() {
            pipe_lines(exe.name.clone(), out, false);
        }
        if let Some(err) = child.stderr.take() {
            pipe_lines(exe.name.clone(), err, true);
        }
        eprintln!(
            "[launch] started {} (pid {}): {}",
            exe.name,
            child.id(),
            exe.command_line()
        );
        procs.push(Proc {
            exe: exe.clone(),
            child,
            status: None,
            forced: false,
        });
    }

    // Watch until a reason to stop.
    let mut stopping = failed;
    while !stopping {
        if opts.stop.load(Ordering::Relaxed) {
            eprintln!("[launch] interrupted: stopping");
            break;
        }
        for p in procs.iter_mut().filter(|p| p.status.is_none()) {
            if let Ok(Some(st)) = p.child.try_wait() {
                p.status = Some(st);
                if !st.success() {
                    eprintln!("[launch] {} failed ({st}): stopping", p.exe.name);
                    failed = true;
                    stopping = true;
                } else if p.exe.shutdown_on_exit {
                    eprintln!("[launch] {} finished: stopping", p.exe.name);
                    stopping = true;
                }
            }
        }
        if procs.iter().all(|p| p.status.is_some()) {
            break;
        }
        std::thread::sleep(Duration::from_millis(50));
    }

    // Stop the rest in reverse start order.
    for p in procs.iter_mut().rev().filter(|p| p.status.is_none()) {
        signal(p, Signal::SIGINT);
        let term_at = Instant::now() + Duration::from_secs_f64(p.exe.sigterm_timeout);
        let kill_at = term_at + Duration::from_secs_f64(p.exe.sigkill_timeout);
        let mut sent_term = false;
        loop {
            if let Ok(Some(st)) = p.child.try_wait() {
                p.status = Some(st);
                break;
            }
            let now = Instant::now();
            if now >= term_at && !sent_term {
                eprintln!(
                    "[launch] {} ignored SIGINT for {:.1} s: SIGTERM",
                    p.exe.name, p.exe.sigterm_timeout
                );
                signal(p, Signal::SIGTERM);
                sent_term = true;
                p.forced = true;
            } else if now >= kill_at {
                eprintln!(
                    "[launch] {} ignored SIGTERM for {:.1} s: SIGKILL",
                    p.exe.name, p.exe.sigkill_timeout
                );
                let _ = p.child.kill();
                p.status = p.child.wait().ok();
                break;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        if p.forced || p.status.is_some_and(|s| !s.success()) {
            failed = true;
        }
    }
    if let Some(g) = &mut guard {
        // Every child is reaped: tell the guard, which removes what they left behind.
        if let Some(mut stdin) = g.stdin.take() {
            let _ = writeln!(stdin, "done");
        }
        let end = Instant::now() + Duration::from_secs(15);
        while Instant::now() < end {
            if let Ok(Some(_)) = g.child.try_wait() {
                break;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }
    let exits = procs
        .iter()
        .map(|p| (p.exe.name.clone(), p.status.and_then(|s| s.code())))
        .collect();
    // Give the log threads a moment to flush the last lines.
    std::thread::sleep(Duration::from_millis(100));
    Ok(RunReport { exits, failed })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::parse;

    fn opts() -> RunOptions {
        RunOptions::default()
    }

    #[test]
    fn shutdown_on_exit_stops_the_others_cleanly() {
        let f = parse(
            "launch:\n  - executable: {cmd: sleep 30, name: long}\n  - executable: {cmd: 'true', name: short, on_exit: shutdown}\n",
            &[],
        )
        .unwrap();
        let t = Instant::now();
        let r = run(&f, &opts()).unwrap();
        // `sleep` dies from SIGINT (no exit code): that counts as not stopping cleanly.
        assert!(t.elapsed() < Duration::from_secs(10));
        assert_eq!(r.exits[1], ("short".to_string(), Some(0)));
        assert_eq!(r.exits[0].1, None);
    }

    #[test]
    fn a_failing_node_fails_the_launch() {
        let f = parse("launch:\n  - executable: {cmd: sh -c 'exit 3', name: bad}\n  - executable: {cmd: sh -c 'trap \"exit 0\" INT TERM; sleep 30 & wait', name: good}\n", &[]).unwrap();
        let r = run(&f, &opts()).unwrap();
        assert!(r.failed);
        assert_eq!(r.exits[0], ("bad".to_string(), Some(3)));
        assert_eq!(r.exits[1], ("good".to_string(), Some(0)));
        let f = parse("launch:\n  - executable: {cmd: /nonexistent/binary}\n", &[]).unwrap();
        assert!(run(&f, &opts()).unwrap().failed);
    }

    #[test]
    fn a_child_ignoring_sigint_and_sigterm_is_killed_after_its_timeouts() {
        let f = parse("launch:\n  - executable: {cmd: sh -c 'trap \"\" INT TERM; while :; do sleep 0.1; done', name: stubborn, sigterm_timeout: 0.3, sigkill_timeout: 0.3}\n  - executable: {cmd: sleep 0.5, on_exit: shutdown}\n", &[]).unwrap();
        let t = Instant::now();
        let r = run(&f, &opts()).unwrap();
        assert!(r.failed, "a forced stop is a failure");
        assert_eq!(r.exits[0].1, None, "killed by a signal");
        assert!(t.elapsed() < Duration::from_secs(5));
    }

    #[test]
    fn all_finishing_cleanly_is_success() {
        let f = parse("launch:\n  - executable: {cmd: 'true'}\n  - executable: {cmd: 'sh -c \"echo hi\"', on_exit: shutdown}\n", &[]).unwrap();
        let r = run(&f, &opts()).unwrap();
        assert!(!r.failed, "{r:?}");
    }
}
