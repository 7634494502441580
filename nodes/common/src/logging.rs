//! `tracing` for the nodes: `RUST_LOG` if set, else [`DEFAULT_FILTER`]; to standard error, in
//! colour only on a terminal. A few messages of the DDS stack that are harmless in this suite
//! are dropped by [`harmless_dds_message`], each for a stated reason; everything else the DDS
//! stack says at WARN or ERROR (incompatible QoS, a type conflict, a lost peer, …) shows.

use std::io::IsTerminal;
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Mutex, PoisonError};
use tracing::field::{Field, Visit};
use tracing::{Event, Metadata};
use tracing_subscriber::layer::{Context, Filter, SubscriberExt as _};
use tracing_subscriber::util::SubscriberInitExt as _;
use tracing_subscriber::Layer as _;

/// Our crates at `info`, the DDS stack (RustDDS, ros2-client) at `warn`, so its real problems
/// show; the ONNX runtime (tract, when an ONNX actor is loaded) at `warn` too (its `info` lines
/// only name the CPU kernels it picked).
pub const DEFAULT_FILTER: &str = "info,rustdds=warn,ros2_client=warn,tract_linalg=warn,tract_core=warn,tract_onnx=warn,tract_hir=warn";

/// GUID prefixes (hex, as RustDDS prints them) of this process's own participants.
static OWN_PARTICIPANTS: Mutex<Vec<String>> = Mutex::new(Vec::new());
/// Whether this process's participants are all loopback-only.
static LOOPBACK_ONLY: AtomicBool = AtomicBool::new(true);

/// Participants being built: their prefix is not known yet, so "No locators" messages are held.
static BUILDING: AtomicUsize = AtomicUsize::new(0);
/// "No locators" messages held while a participant was being built: (reader prefix, message).
static HELD: Mutex<Vec<(String, String)>> = Mutex::new(Vec::new());

/// Call before building a participant, then [`own_participant`] with its GUID prefix.
pub fn participant_building() {
    BUILDING.fetch_add(1, Ordering::SeqCst);
}

/// Call when building a participant failed: held messages are logged.
pub fn participant_build_failed() {
    let _ = BUILDING.fetch_update(Ordering::SeqCst, Ordering::SeqCst, |n| n.checked_sub(1));
    let held = std::mem::take(&mut *HELD.lock().unwrap_or_else(PoisonError::into_inner));
    for (_, msg) in held {
        tracing::warn!(target: "rustdds::rtps::writer", "{msg}");
    }
}

/// Records a participant of this process (see [`harmless_dds_message`]); messages held while
/// it was built that are not about its own readers are logged now.
pub fn own_participant(guid_prefix_hex: String, loopback_only: bool) {
    if !loopback_only {
        LOOPBACK_ONLY.store(false, Ordering::Relaxed);
    }
    let own = {
        let mut own = OWN_PARTICIPANTS
            .lock()
            .unwrap_or_else(PoisonError::into_inner);
        own.push(guid_prefix_hex);
        own.clone()
    };
    let _ = BUILDING.fetch_update(Ordering::SeqCst, Ordering::SeqCst, |n| n.checked_sub(1));
    let held = std::mem::take(&mut *HELD.lock().unwrap_or_else(PoisonError::into_inner));
    for (prefix, msg) in held {
        if !own.contains(&prefix) {
            tracing::warn!(target: "rustdds::rtps::writer", "{msg}");
        }
    }
}

/// Whether a RustDDS message is harmless here (and why):
/// - "send_message_to_readers: No locators for RtpsReaderProxy { remote_reader_guid: GUID
///   {<own prefix> …": RustDDS discovers its own participant's readers; with loopback-only
///   networking they have only loopback locators, which its fallback route does not use, so
///   a writer sends nothing to a reader in its own process. None of our nodes reads what it
///   writes itself; a remote reader without locators is still reported.
/// - "… Message size = N": RustDDS notes every datagram above 1500 bytes; UDP fragments or
///   (loopback) carries them, nothing is lost.
/// - "No multicast joins succeeded for group …" with loopback-only networking
///   (`ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST` or `OFF`): the loopback interface has no multicast; discovery goes to the
///   well-known unicast ports on 127.0.0.1 instead. Without loopback-only it is reported.
/// - "leave_multicast_group: …": leaving the discovery multicast group when a participant is
///   dropped fails where the group was joined on another interface (loopback-only, network
///   namespaces); the socket is closed right after, which leaves the group anyway.
///
/// With DDS Security (RustDDS's builtin plugins):
/// - "Local reader|writer GUID {P …} and remote writer|reader GUID {P …} have incompatible
///   security, ignoring the remote." with both GUIDs of one participant: it discovers its own
///   builtin endpoints and rightly does not talk to itself.
/// - The crypto-token exchange after a match: "Could not find a remote EndpointCryptoHandle …",
///   "Failed to send message to readers|writers. Encoding failed: SecurityError { msg: \"Could
///   not find a remote EndpointCryptoHandle …", "Failed to set remote … crypto tokens. Storing
///   them & trying again later.", "Could not find EndpointSecurityAttributes for remote GUID …":
///   harmless between endpoints of the same participant, and for a remote participant during
///   [`KEY_EXCHANGE_GRACE`] after it is first named (the tokens follow the match). Later they are
///   real (a reader that never gets its keys) and reported. Likewise "Received handshake message
///   that is not related to the message that we have sent. Ignoring." (both sides began the
///   handshake at once; one completes).
pub fn harmless_dds_message(msg: &str) -> bool {
    if is_security_noise(msg) {
        return true;
    }
    if msg.starts_with("leave_multicast_group:") {
        return true;
    }
    if msg.starts_with("No multicast joins succeeded for group ") {
        return LOOPBACK_ONLY.load(Ordering::Relaxed);
    }
    if let Some((_, n)) = msg.split_once("Message size = ") {
        return (msg.starts_with("send_to") || msg.starts_with("try_send_to"))
            && !n.is_empty()
            && n.bytes().all(|b| b.is_ascii_digit());
    }
    if let Some(rest) = msg.strip_prefix(
        "send_message_to_readers: No locators for RtpsReaderProxy { remote_reader_guid: GUID {",
    ) {
        let prefix: String = rest.chars().take_while(char::is_ascii_hexdigit).collect();
        let own = OWN_PARTICIPANTS
            .lock()
            .unwrap_or_else(PoisonError::into_inner);
        if own.contains(&prefix) {
            return true;
        }
        if BUILDING.load(Ordering::SeqCst) > 0 {
            // Perhaps the participant being built: decided once its prefix is known.
            HELD.lock()
                .unwrap_or_else(PoisonError::into_inner)
                .push((prefix, msg.to_string()));
            return true;
        }
        return false;
    }
    false
}

/// How long after a remote participant is first named its key exchange may still be going on.
pub const KEY_EXCHANGE_GRACE: std::time::Duration = std::time::Duration::from_secs(5);

/// Remote participants (GUID prefixes) named by a key-exchange message, and when first.
static KEY_EXCHANGES: Mutex<Vec<(String, std::time::Instant)>> = Mutex::new(Vec::new());

/// The GUID prefixes a message names (`GUID {<hex>`), in order.
fn guid_prefixes(msg: &str) -> Vec<String> {
    msg.split("GUID {")
        .skip(1)
        .map(|r| {
            r.chars()
                .take_while(char::is_ascii_hexdigit)
                .collect::<String>()
        })
        .filter(|p| p.len() == 24)
        .collect()
}

fn is_security_noise(msg: &str) -> bool {
    // Both sides began the handshake at once; the stale reply is ignored and one handshake
    // completes (harmless during the key exchange of that peer).
    if let Some(p) = msg.strip_prefix(
        "Received handshake message that is not related to the message that we have sent. \
         Ignoring. Remote guid prefix: ",
    ) {
        return in_key_exchange(p.trim().to_string());
    }
    let prefixes = guid_prefixes(msg);
    if prefixes.is_empty() {
        return false;
    }
    let same_participant = prefixes.iter().all(|p| *p == prefixes[0]);
    if msg.ends_with("have incompatible security, ignoring the remote.") {
        return same_participant && prefixes.len() == 2;
    }
    let key_exchange = msg.starts_with("Could not find a remote EndpointCryptoHandle for the")
        || (msg.starts_with("Failed to send message to ")
            && msg.contains("Encoding failed: SecurityError { msg: \"Could not find a remote EndpointCryptoHandle"))
        || (msg.starts_with("Failed to set remote ")
            && msg.contains("crypto tokens. Storing them & trying again later."))
        || msg.starts_with("Could not find EndpointSecurityAttributes for remote GUID");
    if !key_exchange {
        return false;
    }
    let own = OWN_PARTICIPANTS
        .lock()
        .unwrap_or_else(PoisonError::into_inner)
        .clone();
    if same_participant && (own.contains(&prefixes[0]) || BUILDING.load(Ordering::SeqCst) > 0) {
        return true;
    }
    // The remote participant: the one that is not ours (else the last named).
    let remote = prefixes
        .iter()
        .find(|p| !own.contains(p))
        .or(prefixes.last())
        .cloned()
        .unwrap_or_default();
    in_key_exchange(remote)
}

/// Whether the remote participant `remote` was first named less than [`KEY_EXCHANGE_GRACE`] ago.
fn in_key_exchange(remote: String) -> bool {
    let now = std::time::Instant::now();
    let mut seen = KEY_EXCHANGES.lock().unwrap_or_else(PoisonError::into_inner);
    let first = match seen.iter().find(|(p, _)| *p == remote) {
        Some((_, t)) => *t,
        None => {
            seen.push((remote, now));
            now
        }
    };
    now.duration_since(first) < KEY_EXCHANGE_GRACE
}

/// Rejected traffic of an unauthenticated participant (DDS Security): logged at most once per
/// [`REJECTION_LOG_INTERVAL`], each one counted (the count and the latest show in /diagnostics).
pub const REJECTION_LOG_INTERVAL: std::time::Duration = std::time::Duration::from_secs(10);
static LAST_REJECTION_LOGGED: Mutex<Option<std::time::Instant>> = Mutex::new(None);
static REJECTIONS: AtomicU64 = AtomicU64::new(0);

/// Whether `msg` is a security rejection already logged within the interval (so not printed).
fn repeated_rejection(msg: &str) -> bool {
    if !msg.starts_with("Received an unprotected message containing") {
        return false;
    }
    let n = REJECTIONS.fetch_add(1, Ordering::Relaxed) + 1;
    let now = std::time::Instant::now();
    let mut last = LAST_REJECTION_LOGGED
        .lock()
        .unwrap_or_else(PoisonError::into_inner);
    match *last {
        Some(t) if now.duration_since(t) < REJECTION_LOG_INTERVAL => true,
        _ => {
            *last = Some(now);
            if n > 1 {
                tracing::warn!(
                    "DDS Security: {n} unprotected messages rejected so far (an unauthenticated \
                     participant on the domain; logged once per {} s)",
                    REJECTION_LOG_INTERVAL.as_secs()
                );
            }
            false
        }
    }
}

/// Unprotected messages rejected by DDS Security so far.
pub fn security_rejections() -> u64 {
    REJECTIONS.load(Ordering::Relaxed)
}

/// WARN and ERROR messages of the DDS stack so far (harmless ones not counted).
static DDS_PROBLEMS: AtomicU64 = AtomicU64::new(0);
/// The latest of them not yet reported on `/diagnostics`.
static DDS_LAST: Mutex<Option<String>> = Mutex::new(None);

/// Counts a WARN/ERROR message of the DDS stack (so `/diagnostics` shows it too).
pub fn record_dds_problem(msg: &str) {
    DDS_PROBLEMS.fetch_add(1, Ordering::Relaxed);
    let mut short: String = msg.chars().take(300).collect();
    if short.len() < msg.len() {
        short.push('…');
    }
    *DDS_LAST.lock().unwrap_or_else(PoisonError::into_inner) = Some(short);
}

/// The DDS stack's problems so far, and the latest one if it has not been taken before.
pub fn take_dds_problems() -> (u64, Option<String>) {
    let last = DDS_LAST
        .lock()
        .unwrap_or_else(PoisonError::into_inner)
        .take();
    (DDS_PROBLEMS.load(Ordering::Relaxed), last)
}

/// Drops the harmless DDS messages and counts the others at WARN and ERROR.
struct DdsNoise;

/// An event's message, and the target of a `log` record (RustDDS logs through `log`; such
/// events arrive with the target `log` and the real one in the field `log.target`).
#[derive(Default)]
struct Message {
    text: String,
    log_target: String,
}

impl Visit for Message {
    fn record_debug(&mut self, field: &Field, value: &dyn std::fmt::Debug) {
        match field.name() {
            "message" => self.text = format!("{value:?}"),
            "log.target" => self.log_target = format!("{value:?}"),
            _ => {}
        }
    }
    fn record_str(&mut self, field: &Field, value: &str) {
        match field.name() {
            "message" => self.text = value.to_string(),
            "log.target" => self.log_target = value.to_string(),
            _ => {}
        }
    }
}

impl<S> Filter<S> for DdsNoise {
    fn enabled(&self, _meta: &Metadata<'_>, _cx: &Context<'_, S>) -> bool {
        true
    }

    fn event_enabled(&self, event: &Event<'_>, _cx: &Context<'_, S>) -> bool {
        let target = event.metadata().target();
        let dds = |t: &str| t.starts_with("rustdds") || t.starts_with("ros2_client");
        if !(target == "log" || dds(target)) {
            return true;
        }
        let mut m = Message::default();
        event.record(&mut m);
        if !(dds(target) || dds(&m.log_target)) {
            return true;
        }
        // ros2-client echoes every /rosout entry into tracing; the node has already logged the
        // same line itself (`RosNode::log_at`), so the echo is a duplicate, not a DDS problem.
        if target.starts_with("ros2_client::rosout") && m.text.starts_with("[rosout] (") {
            return false;
        }
        if harmless_dds_message(&m.text) {
            return false;
        }
        if *event.metadata().level() <= tracing::Level::WARN {
            record_dds_problem(&m.text);
        }
        !repeated_rejection(&m.text)
    }
}

/// Whether to colour log output: standard error is a terminal and `NO_COLOR` is not set.
pub fn colour() -> bool {
    std::io::stderr().is_terminal() && std::env::var_os("NO_COLOR").is_none_or(|v| v.is_empty())
}

/// Initializes `tracing` to standard error.
pub fn init(node: &str) {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(DEFAULT_FILTER));
    let fmt = tracing_subscriber::fmt::layer()
        .with_writer(std::io::stderr)
        .with_ansi(colour())
        .with_target(false)
        .with_filter(DdsNoise);
    let _ = tracing_subscriber::registry()
        .with(filter)
        .with(fmt)
        .try_init();
    tracing::debug!(node, "logging initialized");
}

/// `e` and its causes on one line (`outer: inner: …`) as anyhow's `{:#}` prints them, except
/// that a cause whose message the line already holds is left out: the libraries' errors embed
/// their source's message in their own and also return it from `source()` (for matching).
pub fn error_line(e: &anyhow::Error) -> String {
    let mut line = String::new();
    for cause in e.chain() {
        let m = cause.to_string();
        if line.is_empty() {
            line = m;
        } else if !line.contains(&m) {
            line.push_str(": ");
            line.push_str(&m);
        }
    }
    line
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dds_problems_are_counted_and_the_latest_taken_once() {
        let (before, _) = take_dds_problems();
        record_dds_problem("update_writer_proxy - QoS mismatch Reliability");
        let (n, last) = take_dds_problems();
        assert_eq!(n, before + 1);
        assert_eq!(
            last.as_deref(),
            Some("update_writer_proxy - QoS mismatch Reliability")
        );
        assert_eq!(take_dds_problems(), (n, None));
    }

    #[test]
    fn only_the_stated_messages_are_harmless() {
        own_participant("0112aabbccddeeff00112233".into(), true);
        for m in [
            "leave_multicast_group: Os { code: 19, kind: Uncategorized, message: \"No such device\" }",
            "send_to_locator: Message size = 3824",
            "try_send_to_locator: Message size = 1744",
            "No multicast joins succeeded for group 239.255.0.1; multicast locator will not be advertised.",
            "send_message_to_readers: No locators for RtpsReaderProxy { remote_reader_guid: GUID {0112aabbccddeeff00112233 EntityId::SEDP_BUILTIN_TOPIC_READER}, …",
        ] {
            assert!(harmless_dds_message(m), "{m}");
        }
        // Security: own endpoints, and a key exchange in its first seconds.
        for m in [
            "Local reader GUID {0112aabbccddeeff00112233 EntityId::SPDP_BUILTIN_PARTICIPANT_READER} and remote writer GUID {0112aabbccddeeff00112233 EntityId::SPDP_BUILTIN_PARTICIPANT_WRITER} have incompatible security, ignoring the remote.",
            "Could not find a remote EndpointCryptoHandle for the (local_endpoint_guid, proxy_guid) pair (GUID {0112aabbccddeeff00112233 EntityId {[0, 0, 19] EntityKind::WRITER_NO_KEY_USER_DEFINED}}, GUID {77aabbccddeeff0011223344 EntityId {[0, 0, 22] EntityKind::READER_NO_KEY_USER_DEFINED}})",
        ] {
            assert!(harmless_dds_message(m), "{m}");
        }
        for m in [
            "Local reader GUID {0112aabbccddeeff00112233 EntityId::SPDP_BUILTIN_PARTICIPANT_READER} and remote writer GUID {55aabbccddeeff0011223344 EntityId::SPDP_BUILTIN_PARTICIPANT_WRITER} have incompatible security, ignoring the remote.",
            "send_message_to_readers: No locators for RtpsReaderProxy { remote_reader_guid: GUID {0112ccddccddeeff00112233 EntityId::SEDP_BUILTIN_TOPIC_READER}, …",
            "update_writer_proxy - QoS mismatch Reliability",
            "Inconsistent topic update from GUID {…}: type was: \"a\" new type: \"b\"",
            "send_to_locator: Message size = 3824 and more",
            "Cannot remove Writer GUID {…} : TrySendError::Disconnected(..)",
        ] {
            assert!(!harmless_dds_message(m), "{m}");
        }
    }

    #[test]
    fn error_line_leaves_out_causes_already_in_the_message() {
        #[derive(Debug, thiserror::Error)]
        #[error("reading x: {0}")]
        struct Outer(#[source] std::io::Error);
        let io = || std::io::Error::new(std::io::ErrorKind::NotFound, "gone");
        let e = anyhow::Error::new(Outer(io())).context("loading");
        assert_eq!(error_line(&e), "loading: reading x: gone");
        let plain = anyhow::Error::new(io()).context("loading");
        assert_eq!(error_line(&plain), "loading: gone");
    }
}
