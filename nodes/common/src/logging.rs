/// Initializes `tracing` to standard error: `RUST_LOG` if set, else `info` for our crates and
/// `warn` for the DDS stack.
pub fn init(node: &str) {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| {
        tracing_subscriber::EnvFilter::new("info,rustdds=error,ros2_client=warn")
    });
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_target(false)
        .try_init();
    tracing::debug!(node, "logging initialized");
}
