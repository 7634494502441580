//! `explainer_node`: joins state, preview and command of every step and publishes the SHAP
//! explanation of the command. Explanations run on a worker thread behind a bounded queue, so
//! the control loop is never slowed: when the queue is full, steps are dropped, counted and
//! reported on `/diagnostics`.
//!
//! On SIGINT/SIGTERM it loses nothing it was sent: it keeps reading states, previews and
//! commands until their publishers are gone (or quiet, bounded: `ros2 launch` stops every node
//! at once, so the last command may still be on its way), then explains what is queued
//! (`--drain-timeout-s`) and only then exits.

pub mod core;
pub mod fidelity;
pub mod pool;

use crate::core::{Input, Job, Joined};
use anyhow::Result;
use clap::Parser;
use rlshap_msgs::{
    AccelerationCommand, DiagnosticArray, DiagnosticStatus, Explanation, SpeedLimitPreview, Time,
    VehicleState,
};
use rlshap_node::diag::Diag;
use rlshap_node::explain::{background, build, Method, Precision};
use rlshap_node::qos::diagnostics_profile;
use rlshap_node::ros_log;
use rlshap_node::seq::{Seen, StepSeq};
use rlshap_node::shutdown::Shutdown;
use rlshap_node::{NodeArgs, RosNode, StepKey, WaitSet};
use ros2_client::ros2::LogLevel;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{sync_channel, TrySendError};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Live SHAP explanations of the policy's commands.
#[derive(Debug, Parser)]
#[command(name = "explainer_node", version, about)]
pub struct Args {
    /// Actor model file (safetensors, or ONNX: `.onnx` with `rlshap.*` metadata or a sidecar
    /// `FILE.onnx.json`); default (or ""): the shipped actor embedded in the binary.
    #[arg(long)]
    pub model: Option<String>,
    /// Explanation method.
    #[arg(long, value_enum, default_value_t = Method::Exact)]
    pub method: Method,
    /// Background states CSV (raw values); default (or ""): the background stored in the model.
    #[arg(long)]
    pub background: Option<String>,
    /// Arithmetic precision of the explainer.
    #[arg(long, value_enum, default_value_t = Precision::F32)]
    pub precision: Precision,
    /// Kernel SHAP: coalition samples per state.
    #[arg(long, default_value_t = 2048)]
    pub samples: usize,
    /// Use all cores for one explanation when it is the only step waiting and the other
    /// workers are idle (the realtime case).
    #[arg(long, default_value_t = true, action = clap::ArgAction::Set)]
    pub parallel: bool,
    /// Worker threads explaining queued steps side by side, one state each [default: one per
    /// core].
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..))]
    pub workers: Option<u64>,
    /// Steps waiting to be explained at most; beyond, steps are dropped and counted.
    #[arg(long, default_value_t = 4096, value_parser = clap::value_parser!(u64).range(1..))]
    pub queue: u64,
    /// The amortized explainer's file (`--method amortized`) [default: beside --model,
    /// `<stem>.amortized.safetensors`; for the embedded actor, its embedded file].
    #[arg(long)]
    pub amortized: Option<String>,
    /// Also explain this share of the steps exactly (every round(1/share)-th step by step
    /// number) beside the method, publish the measured gap in /diagnostics and mark the
    /// explanation (status AUDITED, and LOW_FIDELITY above --audit-max-gap); 0: off.
    #[arg(long, default_value_t = 0.0)]
    pub audit_share: f64,
    /// Audit: max |Δφ| of a step above which the explanation is marked low fidelity.
    #[arg(long, default_value_t = fidelity::DEFAULT_AUDIT_MAX_GAP)]
    pub audit_max_gap: f64,
    /// On shutdown: keep explaining queued steps for at most this long (seconds).
    #[arg(long, default_value_t = 60.0)]
    pub drain_timeout_s: f64,
    #[command(flatten)]
    pub node: NodeArgs,
}

pub fn run(args: Args, shutdown: Shutdown) -> Result<()> {
    if !(args.drain_timeout_s.is_finite() && (0.0..=3600.0).contains(&args.drain_timeout_s)) {
        anyhow::bail!("--drain-timeout-s must be within [0, 3600] seconds");
    }
    let topics = args.node.topics()?;
    let model = rlshap_node::model::load_arg(args.model.as_deref())?;
    let bg = background(
        &model,
        args.background
            .as_deref()
            .filter(|p| !p.is_empty())
            .map(std::path::Path::new),
    )?;
    if !(args.audit_share.is_finite() && (0.0..=1.0).contains(&args.audit_share)) {
        anyhow::bail!("--audit-share must be within [0, 1]");
    }
    if !(args.audit_max_gap.is_finite() && args.audit_max_gap >= 0.0) {
        anyhow::bail!("--audit-max-gap must be a finite number ≥ 0");
    }
    let amortized = if args.method == Method::Amortized {
        Some(load_amortized(&args, &model)?)
    } else {
        None
    };
    let serial = match &amortized {
        Some(am) => rlshap_fidelity::build_amortized(&model, args.precision, &bg, am)
            .map_err(|e| anyhow::anyhow!("amortized explainer: {e}"))?,
        None => build(
            args.method,
            &model,
            &bg,
            args.precision,
            args.samples,
            false,
        )?,
    };
    let audit = match fidelity::Audit::every_for_share(args.audit_share) {
        Some(every) if args.method != Method::Exact => Some(fidelity::Audit {
            every,
            exact: build(Method::Exact, &model, &bg, args.precision, 0, false)?,
            max_gap: args.audit_max_gap,
        }),
        _ => None,
    };
    // DeepSHAP's check: against the amortized explainer when there is one for this actor and
    // background, else the cancelled mass.
    let estimate: Option<Box<dyn rlshap_shap::Explainer + Send>> = if args.method == Method::Deep {
        match load_amortized(&args, &model).and_then(|am| {
            rlshap_fidelity::AmortizedExplainer::new(
                &model.actor,
                &model.model_id(),
                &bg,
                am,
                false,
            )
            .map_err(|e| anyhow::anyhow!("{e}"))
        }) {
            Ok(e) => Some(Box::new(e)),
            Err(e) => {
                tracing::info!("DeepSHAP check by cancelled mass (no amortized explainer: {e})");
                None
            }
        }
    } else {
        None
    };
    let checks = fidelity::FidelityChecks::new(args.method == Method::Deep, estimate, audit);
    let checks = checks.active().then(|| Arc::new(checks));
    let parallel = if args.parallel && amortized.is_none() {
        Some(build(
            args.method,
            &model,
            &bg,
            args.precision,
            args.samples,
            true,
        )?)
    } else {
        None
    };
    let workers = args.workers.map_or_else(
        || std::thread::available_parallelism().map_or(1, |n| n.get()),
        |n| n as usize,
    );
    let mut joined = Joined::new(&model, 256)?;
    let model_id = model.model_id();

    let mut ros = RosNode::with_args("explainer_node", &args.node)?;
    let qos = args.node.qos.profile();
    let mut states = ros.subscription::<VehicleState>(&topics.state, &qos)?;
    let mut previews = ros.subscription::<SpeedLimitPreview>(&topics.preview, &qos)?;
    let mut commands = ros.subscription::<AccelerationCommand>(&topics.command, &qos)?;
    let out = ros.publisher::<Explanation>(&topics.explanation, &qos)?;
    let diag = ros.publisher::<DiagnosticArray>(&topics.diagnostics, &diagnostics_profile())?;
    let mut ws = WaitSet::new()?;
    ws.add(&mut states, 0)?;
    ws.add(&mut previews, 1)?;
    ws.add(&mut commands, 2)?;
    ros_log!(
        ros,
        LogLevel::Info,
        "explaining {} with {} ({:?}) against {} background states",
        model_id,
        args.method.name(),
        args.precision,
        bg.len()
    );

    // The worker owns the explainer and the publisher.
    let (tx, rx) = sync_channel::<Job>(args.queue as usize);
    let published = Arc::new(AtomicU64::new(0));
    let failed = Arc::new(AtomicU64::new(0));
    let workers = pool::spawn(
        pool::PoolConfig {
            workers,
            serial,
            parallel,
            model: model.clone(),
            method: args.method.name(),
            model_id: model_id.clone(),
            background_size: bg.len(),
            publish: move |m| out.publish(m).map_err(|e| format!("{e:?}")),
            published: Arc::clone(&published),
            failed: Arc::clone(&failed),
            drain: Duration::from_secs_f64(args.drain_timeout_s.max(0.0)),
            shutdown: shutdown.clone(),
            checks: checks.clone(),
        },
        rx,
    )?;
    let mut low_reported = 0u64;

    let (mut dropped, mut invalid, mut queued, mut outside) = (0u64, 0u64, 0u64, 0u64);
    let mut invalid_reported = 0u64;
    // Steps that never arrived, per input topic (state, preview, command).
    // It is up before the run starts (the launch file starts sim_node last): steps before the
    // first one received count as missed too.
    let mut seqs = [
        StepSeq::from_start(),
        StepSeq::from_start(),
        StepSeq::from_start(),
    ];
    let mut last_diag = Instant::now();
    let mut last_stamp = Time::default();
    // A report: the counters, and `note` (level, message) for one refused or noted step.
    let report = |counts: [u64; 5],
                  seqs: &[StepSeq; 3],
                  jumps: u64,
                  unjoined: u64,
                  undecodable: u64,
                  note: Option<(u8, &str)>,
                  stamp: Time| {
        let [dropped, invalid, backlog, outside, new_invalid] = counts;
        let mut d = Diag::new("explainer_node")
            .value("method", args.method.name())
            .value("explained", published.load(Ordering::Relaxed))
            .value("queued", backlog)
            .value("dropped", dropped)
            .value("invalid_states", invalid)
            .value("outside_training_range", outside)
            .value("state_jumps", jumps)
            .value("unjoined_steps", unjoined)
            .value("undecodable_samples", undecodable)
            .value("missed_states", seqs[0].missed)
            .value("missed_previews", seqs[1].missed)
            .value("missed_commands", seqs[2].missed)
            .value(
                "out_of_order",
                seqs.iter().map(|q| q.out_of_order).sum::<u64>(),
            );
        if let Some(c) = &checks {
            let f = c.stats();
            d = d
                .value("low_fidelity", f.low_fidelity)
                .value("cancelling", f.cancelling)
                .value("audited", f.audited)
                .value("audit_gap_mean", format!("{:.4}", f.audit_gap_mean()))
                .value("audit_gap_max", format!("{:.4}", f.audit_gap_max));
            if f.low_fidelity > 0 {
                d = d.level(
                    DiagnosticStatus::WARN,
                    format!(
                        "{} explanations of low fidelity (latest: {})",
                        f.low_fidelity,
                        f.last_note.as_deref().unwrap_or("")
                    ),
                );
            }
        }
        if seqs.iter().any(StepSeq::faulty) {
            d = d.level(
                DiagnosticStatus::WARN,
                format!(
                    "steps never arrived (states {}, previews {}, commands {}): samples are lost faster than DDS repairs them",
                    seqs[0].missed, seqs[1].missed, seqs[2].missed
                ),
            );
        }
        if dropped > 0 {
            d = d.level(
                DiagnosticStatus::WARN,
                format!("{dropped} steps dropped: the explainer is slower than the control loop"),
            );
        }
        if undecodable > 0 {
            d = d.level(DiagnosticStatus::WARN, "undecodable samples received");
        }
        if new_invalid > 0 {
            d = d.level(
                DiagnosticStatus::ERROR,
                format!("{new_invalid} states not explained in the last second"),
            );
        }
        if let Some((level, msg)) = note {
            d = d.level(level, msg);
        }
        if let Err(e) = diag.publish(d.build(stamp)) {
            tracing::warn!("diagnostics publish failed: {e:?}");
        }
    };
    let mut stop_since: Option<Instant> = None;
    let mut last_input = Instant::now();
    loop {
        if shutdown.requested() {
            let since = *stop_since.get_or_insert_with(Instant::now);
            let peers =
                ros.publishers(&states) + ros.publishers(&previews) + ros.publishers(&commands);
            if peers == 0
                || last_input.max(since).elapsed() >= Duration::from_millis(500)
                || since.elapsed() >= Duration::from_secs(5)
            {
                break;
            }
        }
        ws.wait(Duration::from_millis(if stop_since.is_some() {
            10
        } else {
            50
        }));
        // States first: a restarted run (a jump back) resets the joiner before its step's
        // preview and command arrive.
        let mut inputs: Vec<Input> = states
            .drain()
            .into_iter()
            .map(|(s, _)| Input::State(s))
            .collect();
        inputs.extend(previews.drain().into_iter().map(|(p, _)| Input::Preview(p)));
        inputs.extend(commands.drain().into_iter().map(|(c, _)| Input::Command(c)));
        if !inputs.is_empty() {
            last_input = Instant::now();
        }
        let undecodable = states.errors + previews.errors + commands.errors;
        let backlog = |queued: u64| {
            queued
                .saturating_sub(published.load(Ordering::Relaxed) + failed.load(Ordering::Relaxed))
        };
        for input in inputs {
            let (i, key, what) = match &input {
                Input::State(m) => (
                    0,
                    StepKey {
                        episode: m.episode,
                        step: m.step,
                    },
                    "state",
                ),
                Input::Preview(m) => (
                    1,
                    StepKey {
                        episode: m.episode,
                        step: m.step,
                    },
                    "preview",
                ),
                Input::Command(m) => (
                    2,
                    StepKey {
                        episode: m.episode,
                        step: m.step,
                    },
                    "command",
                ),
            };
            match seqs[i].observe(key) {
                Seen::Gap(n) => ros_log!(
                    ros,
                    LogLevel::Warn,
                    "{n} {what}(s) before episode {} step {} never arrived: they will not be explained",
                    key.episode,
                    key.step
                ),
                Seen::OutOfOrder => ros_log!(
                    ros,
                    LogLevel::Warn,
                    "{what} of episode {} step {} arrived out of order",
                    key.episode,
                    key.step
                ),
                Seen::Next | Seen::Repeat => {}
            }
            let (level, note, stamp) = match joined.offer(input) {
                None => continue,
                Some(Err(why)) => {
                    invalid += 1;
                    ros_log!(ros, LogLevel::Error, "{}", why);
                    (DiagnosticStatus::ERROR, why, last_stamp)
                }
                Some(Ok(job)) => {
                    last_stamp = job.state.header.stamp;
                    let note = (!job.status_detail.is_empty()).then(|| {
                        format!(
                            "episode {} step {}: {}",
                            job.state.episode, job.state.step, job.status_detail
                        )
                    });
                    match tx.try_send(job) {
                        Ok(()) => queued += 1,
                        Err(TrySendError::Full(_)) => dropped += 1,
                        Err(TrySendError::Disconnected(_)) => {
                            ros_log!(ros, LogLevel::Error, "the explanation worker stopped");
                            shutdown.request();
                            stop_since = Some(Instant::now() - Duration::from_secs(5));
                        }
                    }
                    let Some(note) = note else { continue };
                    outside += 1;
                    ros_log!(ros, LogLevel::Warn, "{}", note);
                    (DiagnosticStatus::WARN, note, last_stamp)
                }
            };
            let counts = [dropped, invalid, backlog(queued), outside, 0];
            report(
                counts,
                &seqs,
                joined.jumps(),
                joined.evicted(),
                undecodable,
                Some((level, &note)),
                stamp,
            );
        }
        if let Some(j) = joined.take_jump() {
            ros_log!(ros, LogLevel::Warn, "{}", j);
            let counts = [dropped, invalid, backlog(queued), outside, 0];
            let note = Some((DiagnosticStatus::WARN, j.as_str()));
            report(
                counts,
                &seqs,
                joined.jumps(),
                joined.evicted(),
                undecodable,
                note,
                last_stamp,
            );
        }
        if let Some(c) = &checks {
            let f = c.stats();
            if f.low_fidelity > low_reported && last_diag.elapsed() >= Duration::from_secs(1) {
                ros_log!(
                    ros,
                    LogLevel::Warn,
                    "{} explanations of low fidelity so far ({} new; latest: {})",
                    f.low_fidelity,
                    f.low_fidelity - low_reported,
                    f.last_note.as_deref().unwrap_or("")
                );
                low_reported = f.low_fidelity;
            }
        }
        if last_diag.elapsed() >= Duration::from_secs(1) {
            let counts = [
                dropped,
                invalid,
                backlog(queued),
                outside,
                invalid - invalid_reported,
            ];
            invalid_reported = invalid;
            report(
                counts,
                &seqs,
                joined.jumps(),
                joined.evicted(),
                undecodable,
                None,
                last_stamp,
            );
            last_diag = Instant::now();
        }
    }
    drop(tx);
    for w in workers {
        let _ = w.join();
    }
    if let Some(c) = &checks {
        let f = c.stats();
        if f.low_fidelity > low_reported {
            ros_log!(
                ros,
                LogLevel::Warn,
                "{} explanations of low fidelity ({} by DeepSHAP's cancellation check; latest: {})",
                f.low_fidelity,
                f.cancelling,
                f.last_note.as_deref().unwrap_or("")
            );
        }
        if f.audited > 0 {
            ros_log!(
                ros,
                LogLevel::Info,
                "audit: {} steps also explained exactly, max |Δφ| mean {:.4}, largest {:.4}",
                f.audited,
                f.audit_gap_mean(),
                f.audit_gap_max
            );
        }
    }
    ros_log!(
        ros,
        LogLevel::Info,
        "stopping: {} explained, {dropped} dropped, {invalid} invalid, {} failed; missed {} states, {} previews, {} commands",
        published.load(Ordering::Relaxed),
        failed.load(Ordering::Relaxed),
        seqs[0].missed,
        seqs[1].missed,
        seqs[2].missed
    );
    Ok(())
}

/// The amortized explainer's file: `--amortized`, else beside `--model`, else (the embedded
/// actor) the embedded file.
fn load_amortized(
    args: &Args,
    model: &rlshap_nn::ActorModel,
) -> Result<rlshap_fidelity::AmortizedModel> {
    let explicit = args.amortized.as_deref().filter(|p| !p.is_empty());
    let from_model = args
        .model
        .as_deref()
        .filter(|p| !p.is_empty())
        .map(|p| rlshap_fidelity::amortized_path(std::path::Path::new(p)));
    match (explicit, from_model) {
        (Some(p), _) => rlshap_fidelity::AmortizedModel::load(std::path::Path::new(p)),
        (None, Some(p)) => rlshap_fidelity::AmortizedModel::load(&p),
        (None, None) => {
            rlshap_fidelity::AmortizedModel::from_bytes(rlshap_node::model::EMBEDDED_AMORTIZED)
                .map_err(|e| format!("embedded amortized explainer of {}: {e}", model.model_id()))
        }
    }
    .map_err(|e| anyhow::anyhow!("{e}"))
}
