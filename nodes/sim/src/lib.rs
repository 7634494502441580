//! `sim_node`: publishes the vehicle state, the speed-limit preview and `/clock`, and steps the
//! simulator with the commands it receives.
//!
//! - `lockstep`: steps as soon as the command for the current step arrives (deterministic, as
//!   fast as the policy answers); re-sends the current state if no command comes for a while
//!   (a restarted policy node picks up where the old one stopped).
//! - `realtime`: steps at a fixed wall-clock rate with the latest command; without a valid
//!   command for `--command-timeout-ms` it coasts or brakes and says so.
//!
//! With `--explanation-lag N` (lockstep), the simulator also waits for the explanations: it
//! applies the command of step k only when at most N earlier steps are still unexplained, and
//! before it exits every explanation has arrived (each wait bounded by
//! `--explanation-timeout-ms`, after which it goes on, says so and counts it). The explainer's
//! backlog is then at most N steps at any time and empty when the episode ends, so a launch
//! that stops every node at once (`ros2 launch`) loses no explanation; N > 0 keeps policy and
//! explainer working in parallel.

pub mod core;

use crate::core::{Outputs, SimCore};
use anyhow::{bail, Result};
use clap::{Parser, ValueEnum};
use rlshap_msgs::{
    AccelerationCommand, Clock, DiagnosticArray, DiagnosticStatus, Explanation, SpeedLimitPreview,
    VehicleState,
};
use rlshap_node::diag::Diag;
use rlshap_node::qos::{clock_profile, diagnostics_profile};
use rlshap_node::ros_log;
use rlshap_node::shutdown::Shutdown;
use rlshap_node::{NodeArgs, RosNode, Sub, WaitSet};
use rlshap_sim::{EnvConfig, Preset, TrackSource};
use ros2_client::ros2::LogLevel;
use ros2_client::Publisher;
use std::path::PathBuf;
use std::time::{Duration, Instant};

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Mode {
    Lockstep,
    Realtime,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum TimeoutAction {
    /// Action 0: the vehicle coasts (drag and rolling resistance only).
    Coast,
    /// Action −1: full braking.
    Brake,
}

/// The LongiControl simulator as a ROS 2 node.
#[derive(Debug, Parser)]
#[command(name = "sim_node", version, about)]
pub struct Args {
    /// Stepping mode.
    #[arg(long, value_enum, default_value_t = Mode::Lockstep)]
    pub mode: Mode,
    /// Fixed route [default: paper].
    #[arg(long, value_enum, group = "track_src")]
    pub preset: Option<Preset>,
    /// Random tracks drawn as the original after `seed(N)`, a new one per episode.
    #[arg(long, group = "track_src")]
    pub seed: Option<u64>,
    /// Route from a `*_track.json` file.
    #[arg(long, group = "track_src")]
    pub track: Option<PathBuf>,
    /// Episodes to drive before exiting.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..))]
    pub episodes: u32,
    /// Step limit per episode (the original's 1800).
    #[arg(long, default_value_t = rlshap_sim::MAX_EPISODE_STEPS)]
    pub max_steps: u32,
    /// Realtime: steps per second of wall time.
    #[arg(long, default_value_t = 10.0)]
    pub rate_hz: f64,
    /// Realtime: a command older than this is not used; the timeout action applies.
    #[arg(long, default_value_t = 300)]
    pub command_timeout_ms: u64,
    /// Realtime: what the vehicle does without a valid command.
    #[arg(long, value_enum, default_value_t = TimeoutAction::Coast)]
    pub timeout_action: TimeoutAction,
    /// Lockstep: re-send the current state when no command came for this long.
    #[arg(long, default_value_t = 1000)]
    pub resend_ms: u64,
    /// Lockstep: also wait for the explanations, at most this many steps behind (0: each step
    /// waits for the explanation of the previous one). Default: do not wait.
    #[arg(long, value_parser = clap::value_parser!(u32).range(0..=4096))]
    pub explanation_lag: Option<u32>,
    /// Lockstep with --explanation-lag: go on without an explanation after this long (ms).
    #[arg(long, default_value_t = 10_000, value_parser = clap::value_parser!(u64).range(1..=3_600_000))]
    pub explanation_timeout_ms: u64,
    /// Before the first state: wait for this many subscribers on the state topic.
    #[arg(long, default_value_t = 1)]
    pub wait_subscribers: usize,
    /// Give up waiting for subscribers and the policy after this long (seconds).
    #[arg(long, default_value_t = 30.0)]
    pub match_timeout_s: f64,
    /// After the last episode: keep the node up this long so reliable samples are delivered.
    #[arg(long, default_value_t = 500)]
    pub linger_ms: u64,
    #[command(flatten)]
    pub node: NodeArgs,
}

impl Args {
    fn track_source(&self) -> TrackSource {
        if let Some(p) = &self.track {
            TrackSource::File(p.clone())
        } else if let Some(s) = self.seed {
            TrackSource::Seed(s)
        } else {
            TrackSource::Preset(self.preset.unwrap_or_default())
        }
    }
}

struct Io {
    state: Publisher<VehicleState>,
    preview: Publisher<SpeedLimitPreview>,
    clock: Publisher<Clock>,
    diag: Publisher<DiagnosticArray>,
    commands: Sub<AccelerationCommand>,
    explanations: Option<Sub<Explanation>>,
    waitset: WaitSet,
    /// Last: fields drop in order, and endpoints must go while their participant still runs
    /// (else RustDDS logs "Cannot remove Writer … Disconnected").
    ros: RosNode,
}

impl Io {
    fn publish(&self, o: &Outputs) {
        // Clock first, so a subscriber using sim time has it before the data.
        for r in [
            self.clock.publish(o.clock).map_err(|e| format!("{e:?}")),
            self.preview
                .publish(o.preview.clone())
                .map_err(|e| format!("{e:?}")),
            self.state
                .publish(o.state.clone())
                .map_err(|e| format!("{e:?}")),
        ] {
            if let Err(e) = r {
                tracing::warn!("publish failed: {e}");
            }
        }
    }
}

#[derive(Default, Debug)]
struct Counters {
    ignored: u64,
    invalid: u64,
    resends: u64,
    timeouts: u64,
    explanations_missing: u64,
}

/// Runs the node until the last episode ends or a shutdown is requested.
pub fn run(args: Args, shutdown: Shutdown) -> Result<()> {
    if !(args.rate_hz > 0.0 && args.rate_hz.is_finite()) {
        bail!("--rate-hz must be a positive number");
    }
    if !(args.match_timeout_s.is_finite() && (0.0..=3600.0).contains(&args.match_timeout_s)) {
        bail!("--match-timeout-s must be within [0, 3600] seconds");
    }
    let topics = args.node.topics()?;
    let source = args.track_source();
    let cfg = EnvConfig {
        max_episode_steps: args.max_steps,
        ..EnvConfig::default()
    };
    let env = source.env(cfg).map_err(anyhow::Error::msg)?;
    let mut core = SimCore::new(env, args.episodes);

    let mut ros = RosNode::new("sim_node", args.node.loopback)?;
    let qos = args.node.qos.profile();
    let state = ros.publisher::<VehicleState>(&topics.state, &qos)?;
    let preview = ros.publisher::<SpeedLimitPreview>(&topics.preview, &qos)?;
    let clock = ros.publisher::<Clock>(&topics.clock, &clock_profile())?;
    let diag = ros.publisher::<DiagnosticArray>(&topics.diagnostics, &diagnostics_profile())?;
    let mut commands = ros.subscription::<AccelerationCommand>(&topics.command, &qos)?;
    let mut waitset = WaitSet::new()?;
    waitset.add(&mut commands, 0)?;
    let explanations = match (args.mode, args.explanation_lag) {
        (Mode::Lockstep, Some(_)) => {
            let mut e = ros.subscription::<Explanation>(&topics.explanation, &qos)?;
            waitset.add(&mut e, 1)?;
            Some(e)
        }
        _ => None,
    };
    let mut io = Io {
        ros,
        state,
        preview,
        clock,
        diag,
        commands,
        explanations,
        waitset,
    };

    // Wait for the policy and the consumers, so the first state is not published into the void.
    let timeout = Duration::from_secs_f64(args.match_timeout_s.max(0.0));
    let matched = io.ros.wait_until(timeout, &shutdown, |r| {
        r.subscribers(&io.state) >= args.wait_subscribers
            && r.subscribers(&io.preview) >= args.wait_subscribers
            && r.publishers(&io.commands) >= 1
            && io
                .explanations
                .as_ref()
                .is_none_or(|e| r.publishers(e) >= 1)
    });
    if !matched && !shutdown.requested() {
        ros_log!(io.ros, LogLevel::Warn, "starting without all peers after {:.0} s: {} state subscribers (wanted {}), {} command publishers",
            timeout.as_secs_f64(), io.ros.subscribers(&io.state), args.wait_subscribers, io.ros.publishers(&io.commands));
    }
    if io
        .explanations
        .as_ref()
        .is_some_and(|e| io.ros.publishers(e) == 0)
    {
        io.ros.log(
            LogLevel::Warn,
            "--explanation-lag: no explanation publisher matched; not waiting for explanations",
        );
        io.explanations = None;
    }
    // Let the peers' side of the match settle before the first sample.
    std::thread::sleep(Duration::from_millis(300));
    ros_log!(
        io.ros,
        LogLevel::Info,
        "driving {} episode(s) on {} in {:?} mode",
        args.episodes,
        source.describe(),
        args.mode
    );

    let mut n = Counters::default();
    match args.mode {
        Mode::Lockstep => lockstep(&mut io, &mut core, &args, &shutdown, &mut n),
        Mode::Realtime => realtime(&mut io, &mut core, &args, &shutdown, &mut n),
    }
    let summary = format!(
        "done: {} episode(s), returns {:?}; commands ignored {}, invalid {}, states re-sent {}, command timeouts {}, explanations missing {}",
        core.returns().len(), core.returns(), n.ignored, n.invalid, n.resends, n.timeouts, n.explanations_missing
    );
    ros_log!(io.ros, LogLevel::Info, "{}", summary);
    publish_diag(
        &io,
        &core,
        &n,
        if shutdown.requested() && !core.finished() {
            "stopped"
        } else {
            "finished"
        },
    );
    std::thread::sleep(Duration::from_millis(args.linger_ms));
    Ok(())
}

fn publish_diag(io: &Io, core: &SimCore, n: &Counters, message: &str) {
    let level = if n.timeouts > 0 || n.invalid > 0 || n.explanations_missing > 0 {
        DiagnosticStatus::WARN
    } else {
        DiagnosticStatus::OK
    };
    let d = Diag::new("sim_node")
        .level(level, message)
        .value("episode", core.episode())
        .value("step", core.key().step)
        .value("commands_ignored", n.ignored)
        .value("commands_invalid", n.invalid)
        .value("states_resent", n.resends)
        .value("command_timeouts", n.timeouts)
        .value("explanations_missing", n.explanations_missing)
        .build(core.stamp());
    if let Err(e) = io.diag.publish(d) {
        tracing::warn!("diagnostics publish failed: {e:?}");
    }
}

/// The valid command for the current step among the received ones, counting the others.
fn matching_command(io: &mut Io, core: &SimCore, n: &mut Counters) -> Option<f64> {
    let key = core.key();
    let mut found = None;
    for (c, _) in io.commands.drain() {
        if c.episode != key.episode || c.step != key.step {
            n.ignored += 1;
            tracing::debug!(
                episode = c.episode,
                step = c.step,
                "ignoring a command for another step"
            );
            continue;
        }
        if !c.action.is_finite() {
            n.invalid += 1;
            ros_log!(
                io.ros,
                LogLevel::Warn,
                "ignoring a non-finite command for step {}",
                c.step
            );
            continue;
        }
        found = Some(c.action.clamp(-1.0, 1.0));
    }
    found
}

/// Lockstep with `--explanation-lag`: the steps whose command was applied and whose
/// explanation has not arrived, oldest first, with when each began to wait.
struct Unexplained {
    lag: usize,
    timeout: Duration,
    steps: std::collections::VecDeque<((u32, u32), Instant)>,
    /// Explanations that came before their command was applied here: the explainer has the
    /// command as soon as the policy publishes it, while this node may still hold it back.
    early: std::collections::BTreeSet<(u32, u32)>,
}

impl Unexplained {
    fn receive(&mut self, io: &mut Io) {
        if let Some(e) = &mut io.explanations {
            for (x, _) in e.drain() {
                let key = (x.episode, x.step);
                let before = self.steps.len();
                self.steps.retain(|(k, _)| *k != key);
                if self.steps.len() == before {
                    self.early.insert(key);
                    while self.early.len() > 4096 {
                        self.early.pop_first();
                    }
                }
            }
        }
    }

    /// The command of step `key` was applied: its explanation is now awaited.
    fn applied(&mut self, key: (u32, u32)) {
        if !self.early.remove(&key) {
            self.steps.push_back((key, Instant::now()));
        }
    }

    /// Gives up on explanations waited for too long, saying so.
    fn expire(&mut self, io: &Io, n: &mut Counters) {
        while let Some(((ep, step), since)) = self.steps.front().copied() {
            if since.elapsed() < self.timeout {
                break;
            }
            n.explanations_missing += 1;
            io.ros.log(
                LogLevel::Warn,
                &format!(
                    "no explanation of episode {ep} step {step} after {} ms: going on without it",
                    self.timeout.as_millis()
                ),
            );
            self.steps.pop_front();
        }
    }

    /// Waits until every explanation has arrived (or timed out), or a shutdown.
    fn wait_all(&mut self, io: &mut Io, shutdown: &Shutdown, n: &mut Counters) {
        while !self.steps.is_empty() && !shutdown.requested() {
            io.waitset.wait(Duration::from_millis(20));
            self.receive(io);
            self.expire(io, n);
        }
    }
}

fn lockstep(io: &mut Io, core: &mut SimCore, args: &Args, shutdown: &Shutdown, n: &mut Counters) {
    let resend = Duration::from_millis(args.resend_ms.max(10));
    let mut unexplained = args
        .explanation_lag
        .filter(|_| io.explanations.is_some())
        .map(|lag| Unexplained {
            lag: lag as usize,
            timeout: Duration::from_millis(args.explanation_timeout_ms),
            steps: Default::default(),
            early: Default::default(),
        });
    let mut current = core.outputs();
    io.publish(&current);
    let mut sent_at = Instant::now();
    let mut last_diag = Instant::now();
    // The command for the current step, waiting for the explanations to catch up.
    let mut ready: Option<f64> = None;
    while !shutdown.requested() {
        io.waitset.wait(Duration::from_millis(20));
        if ready.is_none() {
            ready = matching_command(io, core, n);
        }
        let may_step = match &mut unexplained {
            None => true,
            Some(u) => {
                u.receive(io);
                u.expire(io, n);
                u.steps.len() <= u.lag
            }
        };
        if let (Some(action), true) = (ready, may_step) {
            ready = None;
            let key = core.key();
            current = core.apply(action);
            if let Some(u) = &mut unexplained {
                u.applied((key.episode, key.step));
            }
            io.publish(&current);
            if core.episode_over() {
                let msg = format!(
                    "episode {} ended at step {} ({:.1} m)",
                    core.episode(),
                    current.state.step,
                    current.state.position
                );
                ros_log!(io.ros, LogLevel::Info, "{}", msg);
                if let Some(u) = &mut unexplained {
                    u.wait_all(io, shutdown, n);
                }
                publish_diag(io, core, n, "episode ended");
                if core.finished() {
                    return;
                }
                current = core.next_episode();
                io.publish(&current);
            }
            sent_at = Instant::now();
        } else if ready.is_none() && sent_at.elapsed() >= resend {
            n.resends += 1;
            tracing::info!(
                step = current.state.step,
                "no command yet: re-sending the current state"
            );
            io.publish(&current);
            sent_at = Instant::now();
        }
        if last_diag.elapsed() >= Duration::from_secs(1) {
            publish_diag(io, core, n, "running");
            last_diag = Instant::now();
        }
    }
}

fn realtime(io: &mut Io, core: &mut SimCore, args: &Args, shutdown: &Shutdown, n: &mut Counters) {
    let period = Duration::from_secs_f64(1.0 / args.rate_hz);
    let timeout = Duration::from_millis(args.command_timeout_ms);
    let fallback = match args.timeout_action {
        TimeoutAction::Coast => 0.0,
        TimeoutAction::Brake => -1.0,
    };
    let mut current = core.outputs();
    io.publish(&current);
    let mut next_tick = Instant::now() + period;
    let mut latest: Option<(f64, Instant)> = None;
    let mut in_timeout = false;
    let mut last_diag = Instant::now();
    while !shutdown.requested() {
        let now = Instant::now();
        if now < next_tick {
            io.waitset
                .wait((next_tick - now).min(Duration::from_millis(20)));
            if let Some(a) = matching_command(io, core, n) {
                latest = Some((a, Instant::now()));
            }
            continue;
        }
        next_tick += period;
        let action = match latest {
            Some((a, at)) if at.elapsed() <= timeout => {
                if in_timeout {
                    ros_log!(io.ros, LogLevel::Info, "commands are back");
                    in_timeout = false;
                }
                a
            }
            _ => {
                n.timeouts += 1;
                if !in_timeout {
                    ros_log!(
                        io.ros,
                        LogLevel::Warn,
                        "no valid command for {} ms: {:?}",
                        timeout.as_millis(),
                        args.timeout_action
                    );
                    in_timeout = true;
                }
                fallback
            }
        };
        current = core.apply(action);
        io.publish(&current);
        if core.episode_over() {
            ros_log!(
                io.ros,
                LogLevel::Info,
                "episode {} ended at step {}",
                core.episode(),
                current.state.step
            );
            if core.finished() {
                return;
            }
            current = core.next_episode();
            io.publish(&current);
            latest = None;
        }
        if last_diag.elapsed() >= Duration::from_secs(1) {
            publish_diag(
                io,
                core,
                n,
                if in_timeout {
                    "command timeout"
                } else {
                    "running"
                },
            );
            last_diag = Instant::now();
        }
    }
}
