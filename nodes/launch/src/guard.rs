//! The launch guard: a small process that `rlshap launch` starts first, in a process group of
//! its own, into which every child of the launch is born. The launcher holds the write end of
//! the guard's stdin; when that closes — the launcher finished, crashed or was killed with
//! SIGKILL — the guard stops whatever is left in the group: SIGINT (so nodes finish cleanly, a
//! recorder finalizes its bag), then SIGTERM after the grace period, then SIGKILL. A process
//! group plus a watcher is the safe-Rust equivalent of `PR_SET_PDEATHSIG` and also covers
//! grandchildren. The terminal's Ctrl-C reaches only the launcher, which stops the children in
//! order.
//!
//! Protocol on stdin, one line each: `grace SECONDS` (SIGINT→SIGTERM), `kill SECONDS`
//! (SIGTERM→SIGKILL), `done` (the launcher stopped everything itself).

use nix::sys::signal::{kill, Signal};
use nix::unistd::{getpgrp, getpid, Pid};
use std::io::BufRead;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;
use std::time::{Duration, Instant};

/// The processes of process group `pgrp` other than `except`, from /proc (zombies excluded).
pub fn group_members(pgrp: i32, except: i32) -> Vec<i32> {
    let Ok(dir) = std::fs::read_dir("/proc") else {
        return Vec::new();
    };
    let mut out = Vec::new();
    for e in dir.flatten() {
        let Some(pid) = e.file_name().to_str().and_then(|s| s.parse::<i32>().ok()) else {
            continue;
        };
        if pid == except {
            continue;
        }
        let Ok(stat) = std::fs::read_to_string(format!("/proc/{pid}/stat")) else {
            continue;
        };
        // "pid (comm) state ppid pgrp ...": comm may hold spaces and parentheses.
        let Some(rest) = stat.rfind(')').map(|i| &stat[i + 1..]) else {
            continue;
        };
        let f: Vec<&str> = rest.split_whitespace().collect();
        if f.len() > 2 && f[0] != "Z" && f[0] != "X" && f[2].parse::<i32>().ok() == Some(pgrp) {
            out.push(pid);
        }
    }
    out
}

fn wait_empty(pgrp: i32, me: i32, within: Duration) -> bool {
    let end = Instant::now() + within;
    loop {
        if group_members(pgrp, me).is_empty() {
            return true;
        }
        if Instant::now() >= end {
            return false;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Runs the guard until the launcher is gone and the group is empty. Returns the exit code.
pub fn main() -> i32 {
    // The guard receives the signals it sends to its own group; it must outlive them.
    let flag = Arc::new(AtomicBool::new(false));
    for sig in [
        signal_hook::consts::SIGINT,
        signal_hook::consts::SIGTERM,
        signal_hook::consts::SIGHUP,
    ] {
        if signal_hook::flag::register(sig, Arc::clone(&flag)).is_err() {
            eprintln!("[launch-guard] cannot install signal handlers");
        }
    }
    let me = getpid().as_raw();
    let pgrp = getpgrp().as_raw();
    let (mut grace, mut kill_after, mut clean) = (10.0f64, 5.0f64, false);
    for line in std::io::stdin().lock().lines() {
        let Ok(line) = line else { break };
        let mut w = line.split_whitespace();
        match (w.next(), w.next().and_then(|v| v.parse::<f64>().ok())) {
            (Some("grace"), Some(s)) if s.is_finite() && s >= 0.0 => grace = s,
            (Some("kill"), Some(s)) if s.is_finite() && s >= 0.0 => kill_after = s,
            (Some("done"), _) => clean = true,
            _ => {}
        }
    }
    let left = group_members(pgrp, me);
    if left.is_empty() {
        return 0;
    }
    let group = Pid::from_raw(-pgrp);
    if clean {
        eprintln!(
            "[launch-guard] processes left behind by the launch's children: {left:?}: SIGTERM"
        );
    } else {
        eprintln!("[launch-guard] rlshap launch is gone: stopping its processes {left:?} (SIGINT)");
        let _ = kill(group, Signal::SIGINT);
        if wait_empty(pgrp, me, Duration::from_secs_f64(grace.min(3600.0))) {
            return 0;
        }
        eprintln!("[launch-guard] still running after {grace:.1} s: SIGTERM");
    }
    let _ = kill(group, Signal::SIGTERM);
    if wait_empty(pgrp, me, Duration::from_secs_f64(kill_after.min(3600.0))) {
        return 0;
    }
    let left = group_members(pgrp, me);
    eprintln!("[launch-guard] still running: SIGKILL {left:?}");
    for pid in left {
        let _ = kill(Pid::from_raw(pid), Signal::SIGKILL);
    }
    wait_empty(pgrp, me, Duration::from_secs(5));
    1
}
