//! `explainer_node`: joins state, preview and command of every step and publishes the SHAP
//! explanation of the command. Explanations run on a worker thread behind a bounded queue, so
//! the control loop is never slowed: when the queue is full, steps are dropped, counted and
//! reported on `/diagnostics`.

pub mod core;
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
use rlshap_node::shutdown::Shutdown;
use rlshap_node::{NodeArgs, RosNode, WaitSet};
use ros2_client::ros2::LogLevel;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{sync_channel, TrySendError};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Live SHAP explanations of the policy's commands.
#[derive(Debug, Parser)]
#[command(name = "explainer_node", version, about)]
pub struct Args {
    /// Actor model file (safetensors); default (or ""): the shipped actor embedded in the binary.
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
    /// On shutdown: keep explaining queued steps for at most this long (seconds).
    #[arg(long, default_value_t = 60.0)]
    pub drain_timeout_s: f64,
    #[command(flatten)]
    pub node: NodeArgs,
}

pub fn run(args: Args, shutdown: Shutdown) -> Result<()> {
    let topics = args.node.topics()?;
    let model = rlshap_node::model::load_arg(args.model.as_deref())?;
    let bg = background(
        &model,
        args.background
            .as_deref()
            .filter(|p| !p.is_empty())
            .map(std::path::Path::new),
    )?;
    let serial = build(
        args.method,
        &model,
        &bg,
        args.precision,
        args.samples,
        false,
    )?;
    let parallel = if args.parallel {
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

    let mut ros = RosNode::new("explainer_node", args.node.loopback)?;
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
    ros.log(
        LogLevel::Info,
        &format!(
            "explaining {} with {} ({:?}) against {} background states",
            model_id,
            args.method.name(),
            args.precision,
            bg.len()
        ),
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
        },
        rx,
    )?;

    let (mut dropped, mut invalid, mut queued) = (0u64, 0u64, 0u64);
    let mut last_diag = Instant::now();
    let mut last_stamp = Time::default();
    while !shutdown.requested() {
        ws.wait(Duration::from_millis(50));
        let mut inputs: Vec<Input> = previews
            .drain()
            .into_iter()
            .map(|(p, _)| Input::Preview(p))
            .collect();
        inputs.extend(states.drain().into_iter().map(|(s, _)| Input::State(s)));
        inputs.extend(commands.drain().into_iter().map(|(c, _)| Input::Command(c)));
        for input in inputs {
            match joined.offer(input) {
                None => {}
                Some(Err(why)) => {
                    invalid += 1;
                    ros.log(LogLevel::Error, &why);
                }
                Some(Ok(job)) => {
                    last_stamp = job.state.header.stamp;
                    match tx.try_send(job) {
                        Ok(()) => queued += 1,
                        Err(TrySendError::Full(_)) => dropped += 1,
                        Err(TrySendError::Disconnected(_)) => {
                            ros.log(LogLevel::Error, "the explanation worker stopped");
                            shutdown.request();
                        }
                    }
                }
            }
        }
        if last_diag.elapsed() >= Duration::from_secs(1) {
            let backlog = queued
                .saturating_sub(published.load(Ordering::Relaxed) + failed.load(Ordering::Relaxed));
            let undecodable = states.errors + previews.errors + commands.errors;
            let mut d = Diag::new("explainer_node")
                .value("method", args.method.name())
                .value("explained", published.load(Ordering::Relaxed))
                .value("queued", backlog)
                .value("dropped", dropped)
                .value("invalid_states", invalid)
                .value("unjoined_steps", joined.evicted())
                .value("undecodable_samples", undecodable);
            if dropped > 0 {
                d = d.level(
                    DiagnosticStatus::WARN,
                    format!(
                        "{dropped} steps dropped: the explainer is slower than the control loop"
                    ),
                );
            }
            if invalid > 0 {
                d = d.level(
                    DiagnosticStatus::ERROR,
                    format!("{invalid} states with non-finite features"),
                );
            }
            if let Err(e) = diag.publish(d.build(last_stamp)) {
                tracing::warn!("diagnostics publish failed: {e:?}");
            }
            last_diag = Instant::now();
        }
    }
    drop(tx);
    for w in workers {
        let _ = w.join();
    }
    ros.log(
        LogLevel::Info,
        &format!(
            "stopping: {} explained, {dropped} dropped, {invalid} invalid, {} failed",
            published.load(Ordering::Relaxed),
            failed.load(Ordering::Relaxed)
        ),
    );
    Ok(())
}
