//! A ROS 2 node over RustDDS: context on `ROS_DOMAIN_ID` with ROS 2's discovery settings
//! (`ROS_AUTOMATIC_DISCOVERY_RANGE`, `ROS_STATIC_PEERS`, see [`crate::discovery`]), typed
//! publishers and subscriptions by absolute topic name, matched-peer counts, `/rosout` logging,
//! and a wait set.

use crate::discovery::{Discovery, PeerRelay};
use anyhow::{anyhow, bail, Context as _, Result};
use rlshap_msgs::RosMsg;
use ros2_client::dds::rustdds::RTPSEntity;
use ros2_client::dds::rustdds::{self, mio1};
use ros2_client::ros2::{LogLevel, QosProfile};
use ros2_client::{
    Context, MessageTypeName, Name, Node, NodeName, NodeOptions, Publisher, Subscription,
};
use std::time::{Duration, Instant};

/// Reads `ROS_DOMAIN_ID` (default 0); an invalid value is an error, not a silent default.
pub fn domain_id() -> Result<u16> {
    match std::env::var("ROS_DOMAIN_ID") {
        Err(_) => Ok(0),
        Ok(s) if s.trim().is_empty() => Ok(0),
        Ok(s) => {
            let d: u16 = s
                .trim()
                .parse()
                .map_err(|_| anyhow!("ROS_DOMAIN_ID='{s}' is not a number"))?;
            if d > 232 {
                bail!("ROS_DOMAIN_ID={d} is out of range (0..=232)");
            }
            Ok(d)
        }
    }
}

/// Waits, when dropped, until the node's spinner thread has finished (bounded: a spinner that
/// does not stop within two seconds is left to the process exit).
struct SpinnerDone(std::sync::mpsc::Receiver<()>);

impl Drop for SpinnerDone {
    fn drop(&mut self) {
        let _ = self.0.recv_timeout(Duration::from_secs(2));
    }
}

/// A node of the suite.
///
/// Fields drop in order: the node (which tells the spinner to stop), then [`SpinnerDone`]
/// (which waits for the spinner's endpoints to go), then this handle of the participant. The
/// spinner's own handle is often the participant's last; without the wait, the participant's
/// event loop could stop before the spinner's parameter services were removed, and RustDDS
/// would log "Cannot remove Reader/Writer … Disconnected" at exit.
pub struct RosNode {
    node: Node,
    _spinner: SpinnerDone,
    ctx: Context,
    name: String,
    discovery: Discovery,
    _relay: Option<PeerRelay>,
}

impl RosNode {
    /// Creates a participant on `ROS_DOMAIN_ID` and a node `/name`, discovering others as
    /// ROS 2's discovery variables say; `loopback_only` (`--loopback`) means
    /// `ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`.
    pub fn new(name: &str, loopback_only: bool) -> Result<RosNode> {
        Self::on_domain(name, domain_id()?, loopback_only)
    }

    /// [`RosNode::new`] on an explicit domain (tests run several suites side by side).
    pub fn on_domain(name: &str, domain: u16, loopback_only: bool) -> Result<RosNode> {
        let discovery = Discovery::from_env(loopback_only)?;
        for w in &discovery.warnings {
            tracing::warn!("{w}");
        }
        // The relay's socket first, so that it hears the participant's first announcement.
        let relay_socket = if discovery.static_peers.is_empty() {
            None
        } else {
            match PeerRelay::bind(domain) {
                Ok(s) => Some(s),
                Err(e) => bail!(
                    "ROS_STATIC_PEERS: no free 127.0.0.1 discovery port on domain {domain} for \
                     announcing to the static peers ({e})"
                ),
            }
        };
        let builder = discovery.apply(rustdds::DomainParticipantBuilder::new(domain));
        crate::logging::participant_building();
        let built = builder.build();
        if built.is_err() {
            crate::logging::participant_build_failed();
        }
        let dp = built.with_context(|| format!("creating a DDS participant on domain {domain}"))?;
        let prefix = format!("{:?}", rustdds::RTPSEntity::guid(&dp).prefix);
        // No multicast is expected on this machine-only ranges (see `logging`).
        let no_multicast = matches!(
            discovery.range,
            crate::discovery::Range::Localhost | crate::discovery::Range::Off
        );
        crate::logging::own_participant(prefix, no_multicast);
        let relay = match relay_socket {
            None => None,
            Some((socket, slot)) => {
                let mut prefix = [0u8; 12];
                prefix.copy_from_slice(&dp.guid().to_bytes()[..12]);
                Some(
                    PeerRelay::start(socket, slot, domain, prefix, discovery.static_peers.clone())
                        .context("starting the static-peers relay")?,
                )
            }
        };
        let ctx = Context::from_domain_participant(dp).context("creating the ROS 2 context")?;
        let ctx2 = ctx.clone();
        let node_name =
            NodeName::new("/", name).map_err(|e| anyhow!("node name '{name}': {e:?}"))?;
        let mut node = ctx
            .new_node(node_name, NodeOptions::new().enable_rosout(true))
            .map_err(|e| anyhow!("creating node '{name}': {e:?}"))?;
        // The spinner keeps the graph (matched peers) up to date.
        let spinner = node.spinner().map_err(|e| anyhow!("node spinner: {e:?}"))?;
        let (done_tx, done_rx) = std::sync::mpsc::channel();
        std::thread::Builder::new()
            .name(format!("{name}-spin"))
            .spawn(move || {
                // `spin` consumes the spinner: its endpoints are gone when it returns.
                let _ = futures::executor::block_on(spinner.spin());
                let _ = done_tx.send(());
            })
            .context("starting the spinner thread")?;
        tracing::info!(
            node = name,
            domain,
            participant = dp_id(&ctx2),
            discovery = %discovery.describe(),
            "ROS 2 node up"
        );
        Ok(RosNode {
            node,
            _spinner: SpinnerDone(done_rx),
            ctx: ctx2,
            name: name.to_string(),
            discovery,
            _relay: relay,
        })
    }

    pub fn name(&self) -> &str {
        &self.name
    }

    /// The discovery settings this node runs with.
    pub fn discovery(&self) -> &Discovery {
        &self.discovery
    }

    /// The underlying DDS participant (for raw, undecoded readers).
    pub fn participant(&self) -> rustdds::DomainParticipant {
        self.ctx.domain_participant()
    }

    fn topic<T: RosMsg>(&mut self, topic: &str, qos: &QosProfile) -> Result<rustdds::Topic> {
        let name = Name::parse(topic).map_err(|e| anyhow!("topic name '{topic}': {e:?}"))?;
        let (pkg, ty) = T::package_and_name();
        self.node
            .create_topic(&name, MessageTypeName::new(pkg, ty), qos)
            .map_err(|e| anyhow!("creating topic {topic}: {e:?}"))
    }

    pub fn publisher<T: RosMsg>(&mut self, topic: &str, qos: &QosProfile) -> Result<Publisher<T>> {
        let t = self.topic::<T>(topic, qos)?;
        self.node
            .create_publisher(&t, None)
            .map_err(|e| anyhow!("publisher on {topic}: {e:?}"))
    }

    pub fn subscription<T: RosMsg + 'static>(
        &mut self,
        topic: &str,
        qos: &QosProfile,
    ) -> Result<Sub<T>> {
        let t = self.topic::<T>(topic, qos)?;
        let inner = self
            .node
            .create_subscription(&t, Some(crate::qos::reader(qos)))
            .map_err(|e| anyhow!("subscription on {topic}: {e:?}"))?;
        Ok(Sub {
            inner,
            topic: topic.to_string(),
            errors: 0,
        })
    }

    /// Matched subscriptions of a publisher.
    pub fn subscribers<T: serde::Serialize>(&self, p: &Publisher<T>) -> usize {
        p.get_subscription_count(&self.node)
    }

    /// Matched publishers of a subscription.
    pub fn publishers<T: 'static>(&self, s: &Sub<T>) -> usize {
        s.inner.get_publisher_count(&self.node)
    }

    /// Logs to `/rosout` (and to tracing) with the caller's file and line; prefer
    /// [`ros_log!`](crate::ros_log), which also names the caller's function.
    #[track_caller]
    pub fn log(&self, level: LogLevel, msg: &str) {
        let at = std::panic::Location::caller();
        self.log_at(level, msg, at.file(), "", at.line());
    }

    /// Logs to `/rosout` (and to tracing), naming the source `file`, `function` and `line`.
    pub fn log_at(&self, level: LogLevel, msg: &str, file: &str, function: &str, line: u32) {
        match level {
            LogLevel::Error | LogLevel::Fatal => tracing::error!("{msg}"),
            LogLevel::Warn => tracing::warn!("{msg}"),
            LogLevel::Debug => tracing::debug!("{msg}"),
            _ => tracing::info!("{msg}"),
        }
        ros2_client::rosout::RosoutRaw::rosout_raw(
            &self.node,
            ros2_client::builtin_interfaces::Time::now(),
            level,
            ros2_client::rosout::RosoutRaw::base_name(&self.node),
            msg,
            file,
            function,
            line,
        );
    }

    /// Waits until `ready()` holds, checking every 10 ms; false on timeout or shutdown.
    pub fn wait_until(
        &self,
        timeout: Duration,
        shutdown: &crate::shutdown::Shutdown,
        mut ready: impl FnMut(&RosNode) -> bool,
    ) -> bool {
        let start = Instant::now();
        while start.elapsed() < timeout && !shutdown.requested() {
            if ready(self) {
                return true;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        ready(self)
    }
}

/// The path of the function this expands in (closures left out), e.g.
/// `rlshap_policy_node::run`.
#[macro_export]
macro_rules! function_name {
    () => {{
        fn here() {}
        fn name_of<T>(_: T) -> &'static str {
            ::std::any::type_name::<T>()
        }
        let mut name = name_of(here);
        name = name.strip_suffix("::here").unwrap_or(name);
        while let Some(outer) = name.strip_suffix("::{{closure}}") {
            name = outer;
        }
        name
    }};
}

/// Logs to `/rosout` and tracing like `format!`, naming the caller's file, function and line:
/// `ros_log!(ros, LogLevel::Warn, "{n} samples late")`.
#[macro_export]
macro_rules! ros_log {
    ($ros:expr, $level:expr, $($arg:tt)+) => {
        $ros.log_at(
            $level,
            &::std::format!($($arg)+),
            ::std::file!(),
            $crate::function_name!(),
            ::std::line!(),
        )
    };
}

fn dp_id(ctx: &Context) -> u16 {
    ctx.domain_participant().participant_id()
}

/// A typed subscription that counts undecodable samples instead of failing.
pub struct Sub<T> {
    pub inner: Subscription<T>,
    pub topic: String,
    pub errors: u64,
}

impl<T: RosMsg + 'static> Sub<T> {
    /// All samples available now. Samples that fail to decode (truncated or foreign payloads)
    /// are counted in `errors` and logged, never returned and never fatal.
    pub fn drain(&mut self) -> Vec<(T, ros2_client::MessageInfo)> {
        let mut out = Vec::new();
        loop {
            match self.inner.take() {
                Ok(Some(m)) => out.push(m),
                Ok(None) => break,
                Err(e) => {
                    self.errors += 1;
                    tracing::warn!(topic = %self.topic, "dropping an undecodable sample: {e:?}");
                    if self.errors > 1_000_000 {
                        break;
                    }
                }
            }
        }
        out
    }
}

/// Blocks until one of the registered subscriptions has data (or a timeout).
pub struct WaitSet {
    poll: mio1::Poll,
    events: mio1::Events,
}

impl WaitSet {
    pub fn new() -> Result<WaitSet> {
        Ok(WaitSet {
            poll: mio1::Poll::new().context("creating a poll")?,
            events: mio1::Events::with_capacity(64),
        })
    }

    pub fn add<T: RosMsg + 'static>(&mut self, sub: &mut Sub<T>, token: usize) -> Result<()> {
        self.poll
            .registry()
            .register(&mut sub.inner, mio1::Token(token), mio1::Interest::READABLE)
            .with_context(|| format!("registering {}", sub.topic))
    }

    /// Waits up to `timeout`; returns the tokens that became readable (possibly none). Callers
    /// drain every subscription anyway, since the readiness is edge-triggered.
    pub fn wait(&mut self, timeout: Duration) -> Vec<usize> {
        if let Err(e) = self.poll.poll(&mut self.events, Some(timeout)) {
            if e.kind() != std::io::ErrorKind::Interrupted {
                tracing::warn!("poll: {e}");
            }
            return Vec::new();
        }
        self.events.iter().map(|e| e.token().0).collect()
    }
}
