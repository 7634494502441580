//! `policy_node`: runs the trained actor on every vehicle state (paired with its speed-limit
//! preview by step) and publishes the acceleration command. A state outside the plausibility
//! envelope gets a safe fallback command and a diagnostics error naming the feature; one
//! outside the training range gets the actor's command and a diagnostics warning; the command
//! is never NaN.

pub mod core;

use crate::core::{Input, PolicyCore};
use anyhow::Result;
use clap::Parser;
use rlshap_msgs::{
    AccelerationCommand, DiagnosticArray, DiagnosticStatus, SpeedLimitPreview, Time, VehicleState,
};
use rlshap_node::diag::Diag;
use rlshap_node::qos::diagnostics_profile;
use rlshap_node::ros_log;
use rlshap_node::shutdown::Shutdown;
use rlshap_node::{NodeArgs, RosNode, WaitSet};
use ros2_client::ros2::LogLevel;
use std::time::{Duration, Instant};

/// The trained actor as a ROS 2 node.
#[derive(Debug, Parser)]
#[command(name = "policy_node", version, about)]
pub struct Args {
    /// Actor model file (safetensors, or ONNX: `.onnx` with `rlshap.*` metadata or a sidecar
    /// `FILE.onnx.json`); default (or ""): the shipped actor embedded in the binary.
    #[arg(long)]
    pub model: Option<String>,
    /// Action sent when the input is invalid (0 coasts, −1 brakes fully).
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub fallback_action: f64,
    #[command(flatten)]
    pub node: NodeArgs,
}

pub fn run(args: Args, shutdown: Shutdown) -> Result<()> {
    let topics = args.node.topics()?;
    let model = rlshap_node::model::load_arg(args.model.as_deref())?;
    let mut core = PolicyCore::new(model, args.fallback_action)?;

    let mut ros = RosNode::with_args("policy_node", &args.node)?;
    let qos = args.node.qos.profile();
    let mut states = ros.subscription::<VehicleState>(&topics.state, &qos)?;
    let mut previews = ros.subscription::<SpeedLimitPreview>(&topics.preview, &qos)?;
    let commands = ros.publisher::<AccelerationCommand>(&topics.command, &qos)?;
    let diag = ros.publisher::<DiagnosticArray>(&topics.diagnostics, &diagnostics_profile())?;
    let mut ws = WaitSet::new()?;
    ws.add(&mut states, 0)?;
    ws.add(&mut previews, 1)?;
    ros_log!(
        ros,
        LogLevel::Info,
        "policy {} ready on {}",
        core.model_id(),
        topics.state
    );

    // One diagnostics report per refused or noted command (each names its step), and one a
    // second otherwise.
    let report = |core: &PolicyCore,
                  state_seq: &rlshap_node::seq::StepSeq,
                  undecodable: u64,
                  note: Option<(u8, &str)>,
                  stamp: Time| {
        let mut d = Diag::new("policy_node")
            .value("model_id", core.model_id())
            .value("commands", core.commands)
            .value("fallbacks", core.fallbacks)
            .value("implausible_inputs", core.implausible)
            .value("outside_training_range", core.outside_training)
            .value("clipped_outputs", core.clipped)
            .value("state_jumps", core.jumps())
            .value("unjoined_steps", core.unjoined())
            .value("undecodable_samples", undecodable)
            .value("missed_states", state_seq.missed);
        if undecodable > 0 {
            d = d.level(DiagnosticStatus::WARN, "undecodable samples received");
        } else if state_seq.faulty() {
            d = d.level(
                DiagnosticStatus::WARN,
                format!("{} states never arrived", state_seq.missed),
            );
        }
        if let Some((level, msg)) = note {
            d = d.level(level, msg);
        }
        if let Err(e) = diag.publish(d.build(stamp)) {
            tracing::warn!("diagnostics publish failed: {e:?}");
        }
    };
    let mut last_diag = Instant::now();
    let mut last_stamp = Time::default();
    // Gaps in the states' steps (samples that never arrived).
    let mut state_seq = rlshap_node::seq::StepSeq::new();
    while !shutdown.requested() {
        ws.wait(Duration::from_millis(50));
        let mut inputs: Vec<Input> = previews
            .drain()
            .into_iter()
            .map(|(p, _)| Input::Preview(p))
            .collect();
        inputs.extend(states.drain().into_iter().map(|(s, _)| Input::State(s)));
        for input in inputs {
            if let Input::State(m) = &input {
                let key = rlshap_node::StepKey {
                    episode: m.episode,
                    step: m.step,
                };
                if let rlshap_node::seq::Seen::Gap(n) = state_seq.observe(key) {
                    ros_log!(
                        ros,
                        LogLevel::Warn,
                        "{n} vehicle state(s) before episode {} step {} never arrived",
                        key.episode,
                        key.step
                    );
                }
            }
            let Some(d) = core.offer(input) else {
                continue;
            };
            last_stamp = d.command.header.stamp;
            let stamp = d.command.header.stamp;
            if let Err(e) = commands.publish(d.command) {
                tracing::warn!("command publish failed: {e:?}");
            }
            let undecodable = states.errors + previews.errors;
            if let Some(p) = &d.problem {
                ros_log!(
                    ros,
                    LogLevel::Error,
                    "{p}: sending the fallback action {}",
                    args.fallback_action
                );
                report(
                    &core,
                    &state_seq,
                    undecodable,
                    Some((DiagnosticStatus::ERROR, p)),
                    stamp,
                );
                last_diag = Instant::now();
            } else if let Some(w) = &d.warning {
                ros_log!(ros, LogLevel::Warn, "{}", w);
                report(
                    &core,
                    &state_seq,
                    undecodable,
                    Some((DiagnosticStatus::WARN, w)),
                    stamp,
                );
                last_diag = Instant::now();
            }
        }
        let undecodable = states.errors + previews.errors;
        if let Some(j) = core.take_jump() {
            ros_log!(ros, LogLevel::Warn, "{}", j);
            report(
                &core,
                &state_seq,
                undecodable,
                Some((DiagnosticStatus::WARN, &j)),
                last_stamp,
            );
            last_diag = Instant::now();
        }
        if last_diag.elapsed() >= Duration::from_secs(1) {
            report(&core, &state_seq, undecodable, None, last_stamp);
            last_diag = Instant::now();
        }
    }
    ros_log!(
        ros,
        LogLevel::Info,
        "stopping after {} commands ({} fallbacks)",
        core.commands,
        core.fallbacks
    );
    std::thread::sleep(Duration::from_millis(200));
    Ok(())
}
