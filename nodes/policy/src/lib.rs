//! `policy_node`: runs the trained actor on every vehicle state (paired with its speed-limit
//! preview by step) and publishes the acceleration command. Invalid input gets a safe fallback
//! command and a diagnostics error; the command is never NaN.

pub mod core;

use crate::core::{Input, PolicyCore};
use anyhow::Result;
use clap::Parser;
use rlshap_msgs::{
    AccelerationCommand, DiagnosticArray, DiagnosticStatus, SpeedLimitPreview, Time, VehicleState,
};
use rlshap_node::diag::Diag;
use rlshap_node::qos::diagnostics_profile;
use rlshap_node::shutdown::Shutdown;
use rlshap_node::{NodeArgs, RosNode, WaitSet};
use ros2_client::ros2::LogLevel;
use std::time::{Duration, Instant};

/// The trained actor as a ROS 2 node.
#[derive(Debug, Parser)]
#[command(name = "policy_node", version, about)]
pub struct Args {
    /// Actor model file (safetensors); default (or ""): the shipped actor embedded in the binary.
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

    let mut ros = RosNode::new("policy_node", args.node.loopback)?;
    let qos = args.node.qos.profile();
    let mut states = ros.subscription::<VehicleState>(&topics.state, &qos)?;
    let mut previews = ros.subscription::<SpeedLimitPreview>(&topics.preview, &qos)?;
    let commands = ros.publisher::<AccelerationCommand>(&topics.command, &qos)?;
    let diag = ros.publisher::<DiagnosticArray>(&topics.diagnostics, &diagnostics_profile())?;
    let mut ws = WaitSet::new()?;
    ws.add(&mut states, 0)?;
    ws.add(&mut previews, 1)?;
    ros.log(
        LogLevel::Info,
        &format!("policy {} ready on {}", core.model_id(), topics.state),
    );

    let mut last_diag = Instant::now();
    let mut last_stamp = Time::default();
    let mut last_problem: Option<String> = None;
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
                    ros.log(
                        LogLevel::Warn,
                        &format!(
                            "{n} vehicle state(s) before episode {} step {} never arrived",
                            key.episode, key.step
                        ),
                    );
                }
            }
            if let Some(d) = core.offer(input) {
                last_stamp = d.command.header.stamp;
                if let Some(p) = &d.problem {
                    ros.log(
                        LogLevel::Error,
                        &format!("{p}: sending the fallback action {}", args.fallback_action),
                    );
                    last_problem = Some(p.clone());
                }
                if let Err(e) = commands.publish(d.command) {
                    tracing::warn!("command publish failed: {e:?}");
                }
            }
        }
        if last_diag.elapsed() >= Duration::from_secs(1) || last_problem.is_some() {
            let undecodable = states.errors + previews.errors;
            let mut d = Diag::new("policy_node")
                .value("model_id", core.model_id())
                .value("commands", core.commands)
                .value("fallbacks", core.fallbacks)
                .value("undecodable_samples", undecodable)
                .value("missed_states", state_seq.missed);
            if let Some(p) = last_problem.take() {
                d = d.level(DiagnosticStatus::ERROR, p);
            } else if undecodable > 0 {
                d = d.level(DiagnosticStatus::WARN, "undecodable samples received");
            } else if state_seq.faulty() {
                d = d.level(
                    DiagnosticStatus::WARN,
                    format!("{} states never arrived", state_seq.missed),
                );
            }
            if let Err(e) = diag.publish(d.build(last_stamp)) {
                tracing::warn!("diagnostics publish failed: {e:?}");
            }
            last_diag = Instant::now();
        }
    }
    ros.log(
        LogLevel::Info,
        &format!(
            "stopping after {} commands ({} fallbacks)",
            core.commands, core.fallbacks
        ),
    );
    std::thread::sleep(Duration::from_millis(200));
    Ok(())
}
