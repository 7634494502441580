//! `rlshap launch` as a user meets it: `--dry-run` prints the command lines Jazzy's launch
//! starts (from nodes/launch/tests/corpus/expected.json) for every shipped launch file; bad
//! numbers and quoting are refused with exit 2 before anything starts; and no process of a launch
//! outlives it — a child that ignores SIGINT and SIGTERM is killed, and when `rlshap launch`
//! itself is SIGKILLed its guard stops the children (SIGINT first, so they can finish cleanly).

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn rlshap() -> Command {
    Command::new(env!("CARGO_BIN_EXE_rlshap"))
}

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

#[test]
fn dry_run_prints_jazzys_command_lines_for_the_shipped_files() {
    let dir = root().join("nodes/launch/tests/corpus");
    let read = |f: &str| -> Value {
        serde_json::from_str(&std::fs::read_to_string(dir.join(f)).expect("corpus file"))
            .expect("corpus json")
    };
    let (spec, expected) = (read("cases.json"), read("expected.json"));
    let mut checked = 0;
    for (case, want) in spec["cases"]
        .as_array()
        .expect("cases")
        .iter()
        .zip(expected["results"].as_array().expect("results"))
    {
        let Some(path) = case["path"].as_str() else {
            continue;
        };
        let args: Vec<String> = case["args"]
            .as_array()
            .expect("args")
            .iter()
            .map(|a| {
                format!(
                    "{}:={}",
                    a[0].as_str().expect("k"),
                    a[1].as_str().expect("v")
                )
            })
            .collect();
        let out = rlshap()
            .current_dir(root())
            .args(["launch", "--dry-run", path])
            .args(&args)
            .output()
            .expect("running rlshap");
        assert!(
            out.status.success(),
            "{}: {}",
            case["name"],
            String::from_utf8_lossy(&out.stderr)
        );
        let got: Vec<String> = String::from_utf8_lossy(&out.stdout)
            .lines()
            .map(|l| l.split_once(": ").expect("NAME: COMMAND").1.to_string())
            .collect();
        let want: Vec<String> = want["processes"]
            .as_array()
            .expect("processes")
            .iter()
            .map(|p| {
                p["cmd"]
                    .as_array()
                    .expect("cmd")
                    .iter()
                    .map(|w| rlshap_launch::shell_quote(w.as_str().expect("word")))
                    .collect::<Vec<_>>()
                    .join(" ")
            })
            .collect();
        assert_eq!(got, want, "{}", case["name"]);
        checked += 1;
    }
    assert_eq!(
        checked, 6,
        "two shipped files × default, overridden, empty arguments"
    );
}

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).expect("writing a launch file");
    p
}

#[test]
fn bad_numbers_and_quoting_are_refused_before_anything_starts() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let mark = tmp.path().join("started");
    for (attr, needle) in [
        ("sigterm_timeout: 1e20", "line 5, column 24"),
        ("sigterm_timeout: 1.0e+20", "within [0, 3600]"),
        ("sigkill_timeout: .nan", "finite"),
        ("sigterm_timeout: 10", "float"),
    ] {
        let f = write(
            tmp.path(),
            "bad.launch.yaml",
            &format!(
                "launch:\n  - executable:\n      cmd: touch {}\n      on_exit: shutdown\n      {attr}\n",
                mark.display()
            ),
        );
        for dry in [true, false] {
            let mut c = rlshap();
            c.arg("launch").arg(&f);
            if dry {
                c.arg("--dry-run");
            }
            let out = c.output().expect("running rlshap");
            let err = String::from_utf8_lossy(&out.stderr);
            assert_eq!(out.status.code(), Some(2), "{attr}: {err}");
            assert!(
                err.contains(needle) && err.contains("bad.launch.yaml"),
                "{attr}: {err}"
            );
            assert!(!mark.exists(), "{attr}: something started");
        }
    }
    let f = write(
        tmp.path(),
        "quote.launch.yaml",
        "launch:\n  - arg: {name: bag, default: x}\n  - executable:\n      cmd: recorder_node --output '$(var bag)'\n",
    );
    let out = rlshap()
        .arg("launch")
        .arg(&f)
        .output()
        .expect("running rlshap");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("line 4, column 35: no closing quotation"),
        "{err}"
    );
}

/// Whether a process is still there (a zombie counts as gone).
fn alive(pid: i32) -> bool {
    std::fs::read_to_string(format!("/proc/{pid}/stat"))
        .ok()
        .and_then(|s| {
            s.rfind(')')
                .map(|i| s[i + 1..].trim_start().starts_with('Z'))
        })
        .is_some_and(|zombie| !zombie)
}

fn wait_for_pid(file: &Path) -> i32 {
    let end = Instant::now() + Duration::from_secs(20);
    loop {
        if let Some(pid) = std::fs::read_to_string(file)
            .ok()
            .and_then(|s| s.trim().parse().ok())
        {
            return pid;
        }
        assert!(Instant::now() < end, "{} never appeared", file.display());
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn wait_gone(pid: i32, within: Duration) -> bool {
    let end = Instant::now() + within;
    while Instant::now() < end {
        if !alive(pid) {
            return true;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    !alive(pid)
}

const STUBBORN: &str =
    "sh -c 'echo $$ > {DIR}/stubborn.pid; trap \"\" INT TERM; while :; do sleep 0.1; done'";
const POLITE: &str = "sh -c 'echo $$ > {DIR}/polite.pid; trap \"echo int > {DIR}/polite.int; exit 0\" INT; while :; do sleep 0.1; done'";

#[test]
fn a_child_ignoring_sigint_and_sigterm_does_not_outlive_the_launch() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let d = tmp.path().display().to_string();
    let f = write(
        tmp.path(),
        "s.launch.yaml",
        &format!(
            "launch:\n  - executable:\n      cmd: {}\n      sigterm_timeout: 0.5\n      sigkill_timeout: 0.5\n  - executable:\n      cmd: sh -c 'sleep 1'\n      on_exit: shutdown\n",
            STUBBORN.replace("{DIR}", &d)
        ),
    );
    let out = rlshap()
        .arg("launch")
        .arg(&f)
        .output()
        .expect("running rlshap");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success(),
        "a forced stop fails the launch: {err}"
    );
    assert!(
        err.contains("ignored SIGINT") && err.contains("ignored SIGTERM"),
        "{err}"
    );
    let pid = wait_for_pid(&tmp.path().join("stubborn.pid"));
    assert!(
        !alive(pid),
        "the stubborn child {pid} outlived rlshap launch"
    );
}

#[test]
fn no_child_outlives_a_sigkilled_launcher() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let d = tmp.path().display().to_string();
    let f = write(
        tmp.path(),
        "k.launch.yaml",
        &format!(
            "launch:\n  - executable:\n      cmd: {}\n      sigterm_timeout: 0.5\n      sigkill_timeout: 0.5\n  - executable:\n      cmd: {}\n      sigterm_timeout: 1.0\n      sigkill_timeout: 1.0\n",
            STUBBORN.replace("{DIR}", &d),
            POLITE.replace("{DIR}", &d)
        ),
    );
    let mut launcher = rlshap()
        .arg("launch")
        .arg(&f)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("starting rlshap launch");
    let stubborn = wait_for_pid(&tmp.path().join("stubborn.pid"));
    let polite = wait_for_pid(&tmp.path().join("polite.pid"));
    launcher.kill().expect("SIGKILL to rlshap launch");
    let _ = launcher.wait();
    assert!(
        wait_gone(polite, Duration::from_secs(5)),
        "the polite child {polite} outlived the launcher"
    );
    assert!(
        tmp.path().join("polite.int").exists(),
        "the polite child was not given SIGINT first"
    );
    assert!(
        wait_gone(stubborn, Duration::from_secs(10)),
        "the child ignoring SIGINT and SIGTERM ({stubborn}) outlived the launcher"
    );
}
