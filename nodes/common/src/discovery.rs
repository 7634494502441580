//! ROS 2 (Jazzy) discovery settings for the RustDDS participant, read from the environment as
//! rcl reads them, and applied the way the rmw implementations apply them:
//!
//! - `ROS_AUTOMATIC_DISCOVERY_RANGE`: `SUBNET` (default: multicast on every interface),
//!   `LOCALHOST` (this machine only: no multicast, only 127.0.0.1 advertised; with static
//!   peers also the local address toward each peer, on which RustDDS then multicasts too), `OFF` (no
//!   discovery, not even on this machine), `SYSTEM_DEFAULT` (RustDDS's own defaults, which are
//!   those of `SUBNET`; static peers are not added, as with rmw_fastrtps).
//! - `ROS_STATIC_PEERS`: `;`-separated IPv4 addresses or host names that are sent unicast
//!   discovery announcements (with `SUBNET` and `LOCALHOST`), so nodes on other machines are
//!   found without multicast. One side listing the other is enough, as in ROS.
//! - `ROS_LOCALHOST_ONLY` (deprecated in Jazzy): `1` means `LOCALHOST` and ignores the other
//!   two variables; either value is honoured with a deprecation warning.
//! - `RLSHAP_LOOPBACK=1` (this project's old switch) is an alias of `LOCALHOST`.
//!
//! RustDDS 0.15 has no unicast peer list (its `DomainParticipantBuilder` offers only an
//! interface filter and same-host loopback discovery), so static peers are served by a
//! [`PeerRelay`]: a socket on one of the 127.0.0.1 discovery ports that RustDDS announces
//! itself to for same-host discovery. The relay forwards this participant's own announcements
//! (nothing else) to the well-known discovery ports of every peer; a peer that hears one
//! answers by unicast, and everything after that is ordinary RustDDS unicast traffic.

use std::net::{IpAddr, Ipv4Addr, SocketAddr, ToSocketAddrs, UdpSocket};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// How far a node looks for others (`ROS_AUTOMATIC_DISCOVERY_RANGE`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Range {
    Off,
    Localhost,
    Subnet,
    SystemDefault,
}

impl Range {
    pub fn name(self) -> &'static str {
        match self {
            Range::Off => "OFF",
            Range::Localhost => "LOCALHOST",
            Range::Subnet => "SUBNET",
            Range::SystemDefault => "SYSTEM_DEFAULT",
        }
    }
}

/// A discovery variable with a value it cannot have.
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum DiscoveryError {
    #[error(
        "ROS_AUTOMATIC_DISCOVERY_RANGE='{0}' is not one of SUBNET, LOCALHOST, OFF, SYSTEM_DEFAULT"
    )]
    Range(String),
    #[error("ROS_LOCALHOST_ONLY='{0}' is neither 0 nor 1")]
    LocalhostOnly(String),
    #[error("ROS_STATIC_PEERS: peer '{peer}' {why}")]
    Peer { peer: String, why: String },
    #[error(
        "RLSHAP_LOOPBACK='{0}' is neither 0 nor 1 (use ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST)"
    )]
    Loopback(String),
}

/// The discovery settings of one participant.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Discovery {
    pub range: Range,
    /// Unicast peers (resolved), only with `SUBNET` and `LOCALHOST`.
    pub static_peers: Vec<Ipv4Addr>,
    /// What the user should know about the settings (deprecated or ignored variables).
    pub warnings: Vec<String>,
}

/// Longest peer entry rcl accepts (`RMW_DISCOVERY_OPTIONS_STATIC_PEERS_MAX_LENGTH` − 1).
const PEER_MAX_LEN: usize = 255;

impl Discovery {
    /// The settings from the process environment; `force_localhost` (a node's `--loopback`)
    /// acts as `ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`.
    pub fn from_env(force_localhost: bool) -> Result<Discovery, DiscoveryError> {
        Self::from_vars(|k| std::env::var(k).ok(), force_localhost, resolve)
    }

    /// [`Discovery::from_env`] over any variable source and name resolver (tests).
    pub fn from_vars(
        var: impl Fn(&str) -> Option<String>,
        force_localhost: bool,
        resolve: impl Fn(&str) -> Result<Ipv4Addr, ResolveError>,
    ) -> Result<Discovery, DiscoveryError> {
        let get = |k: &str| {
            var(k)
                .map(|v| v.trim().to_string())
                .filter(|v| !v.is_empty())
        };
        let mut warnings = Vec::new();
        let localhost_only = match get("ROS_LOCALHOST_ONLY").as_deref() {
            None => None,
            Some("1") => Some(true),
            Some("0") => Some(false),
            Some(v) => return Err(DiscoveryError::LocalhostOnly(v.to_string())),
        };
        let loopback_alias = match get("RLSHAP_LOOPBACK").as_deref() {
            None | Some("0") => false,
            Some("1") => true,
            Some(v) => return Err(DiscoveryError::Loopback(v.to_string())),
        };
        let range_var = get("ROS_AUTOMATIC_DISCOVERY_RANGE");
        let mut range = match range_var.as_deref() {
            None => Range::Subnet,
            Some("SUBNET") => Range::Subnet,
            Some("LOCALHOST") => Range::Localhost,
            Some("OFF") => Range::Off,
            Some("SYSTEM_DEFAULT") => Range::SystemDefault,
            Some(v) => return Err(DiscoveryError::Range(v.to_string())),
        };
        if force_localhost || (loopback_alias && range_var.is_none()) {
            range = Range::Localhost;
        }
        let peers_var = get("ROS_STATIC_PEERS");
        match localhost_only {
            Some(true) => {
                warnings.push(
                    "ROS_LOCALHOST_ONLY is deprecated but still honored if it is enabled: \
                     use ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST instead"
                        .into(),
                );
                if range_var.is_some() || peers_var.is_some() {
                    warnings.push(
                        "ROS_LOCALHOST_ONLY=1: ROS_AUTOMATIC_DISCOVERY_RANGE and \
                         ROS_STATIC_PEERS are ignored"
                            .into(),
                    );
                }
                return Ok(Discovery {
                    range: Range::Localhost,
                    static_peers: Vec::new(),
                    warnings,
                });
            }
            Some(false) => warnings.push(
                "ROS_LOCALHOST_ONLY is deprecated (ROS_LOCALHOST_ONLY=0 changes nothing): \
                 use ROS_AUTOMATIC_DISCOVERY_RANGE and ROS_STATIC_PEERS"
                    .into(),
            ),
            None => {}
        }
        let mut static_peers = Vec::new();
        if let Some(list) = &peers_var {
            for entry in list.split(';').map(str::trim).filter(|e| !e.is_empty()) {
                let peer = parse_peer(entry, &resolve)?;
                if !static_peers.contains(&peer) {
                    static_peers.push(peer);
                }
            }
            match range {
                Range::Off => {
                    warnings.push(
                        "ROS_AUTOMATIC_DISCOVERY_RANGE is set to OFF, but found static peers in \
                         ROS_STATIC_PEERS: ROS_STATIC_PEERS will be ignored"
                            .into(),
                    );
                    static_peers.clear();
                }
                Range::SystemDefault => {
                    warnings.push(
                        "ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT leaves discovery to the \
                         middleware: ROS_STATIC_PEERS will be ignored"
                            .into(),
                    );
                    static_peers.clear();
                }
                Range::Localhost | Range::Subnet => {}
            }
        }
        Ok(Discovery {
            range,
            static_peers,
            warnings,
        })
    }

    /// Configures the participant builder for these settings.
    pub fn apply(
        &self,
        builder: ros2_client::dds::rustdds::DomainParticipantBuilder,
    ) -> ros2_client::dds::rustdds::DomainParticipantBuilder {
        match self.range {
            Range::Subnet | Range::SystemDefault => builder,
            Range::Localhost => {
                // Loopback only, plus the addresses this machine uses to reach its static
                // peers (so they can answer); no interface but loopback takes part in multicast
                // unless a static peer needs it.
                let mut nets = vec![IpAddr::V4(Ipv4Addr::LOCALHOST)];
                for p in &self.static_peers {
                    if let Some(local) = local_address_towards(*p) {
                        if !nets.contains(&local) {
                            nets.push(local);
                        }
                    }
                }
                builder.with_only_networks(nets)
            }
            Range::Off => builder
                .with_only_networks(Vec::<IpAddr>::new())
                .same_host_loopback(false),
        }
    }

    /// One line for the node's start-up log.
    pub fn describe(&self) -> String {
        if self.static_peers.is_empty() {
            self.range.name().to_string()
        } else {
            let peers: Vec<String> = self.static_peers.iter().map(|p| p.to_string()).collect();
            format!("{} + static peers {}", self.range.name(), peers.join(";"))
        }
    }
}

fn parse_peer(
    entry: &str,
    resolve: &impl Fn(&str) -> Result<Ipv4Addr, ResolveError>,
) -> Result<Ipv4Addr, DiscoveryError> {
    let err = |why: &str| DiscoveryError::Peer {
        peer: entry.to_string(),
        why: why.to_string(),
    };
    if entry.len() > PEER_MAX_LEN {
        return Err(err("is longer than 255 characters"));
    }
    if entry.contains('/') {
        return Err(err("is a subnet: list the peers' addresses"));
    }
    match entry.parse::<IpAddr>() {
        Ok(IpAddr::V4(a)) if a.is_unspecified() || a.is_multicast() || a.is_broadcast() => {
            Err(err("is not a unicast address"))
        }
        Ok(IpAddr::V4(a)) => Ok(a),
        Ok(IpAddr::V6(_)) => Err(err("is an IPv6 address: RustDDS speaks IPv4 only")),
        Err(_) if entry.contains(':') => Err(err(
            "is not an address or host name (a port cannot be given: peers are probed on the \
             well-known discovery ports)",
        )),
        Err(_) => resolve(entry).map_err(|why| err(&why.to_string())),
    }
}

/// Why a peer's host name gives no address.
#[derive(Debug, thiserror::Error)]
pub enum ResolveError {
    #[error("cannot be resolved: {0}")]
    Lookup(#[source] std::io::Error),
    #[error("has no IPv4 address")]
    NoIpv4,
}

/// Resolves a host name to its first IPv4 address (as rmw_fastrtps does).
fn resolve(name: &str) -> Result<Ipv4Addr, ResolveError> {
    let addrs = (name, 0u16)
        .to_socket_addrs()
        .map_err(ResolveError::Lookup)?;
    addrs
        .filter_map(|a| match a.ip() {
            IpAddr::V4(v4) => Some(v4),
            IpAddr::V6(_) => None,
        })
        .next()
        .ok_or(ResolveError::NoIpv4)
}

/// The local address the kernel would send from to reach `peer` (no packet is sent).
fn local_address_towards(peer: Ipv4Addr) -> Option<IpAddr> {
    let s = UdpSocket::bind((Ipv4Addr::UNSPECIFIED, 0)).ok()?;
    s.connect((peer, 7400)).ok()?;
    s.local_addr().ok().map(|a| a.ip())
}

/// RTPS well-known ports (spec 9.6.2.3): the SPDP unicast port of participant `pid`.
pub fn spdp_unicast_port(domain: u16, pid: u16) -> u16 {
    7400 + 250 * domain + 10 + 2 * pid
}

/// The 127.0.0.1 discovery slots RustDDS announces itself to (its
/// `SPDP_LOCALHOST_PEER_COUNT`): a relay must sit on one of them to hear its participant.
const LOCALHOST_SLOTS: u16 = 12;

/// Participant ids probed on every static peer (rmw_fastrtps probes 32 with LOCALHOST).
pub const PEER_PARTICIPANTS: u16 = 32;

/// Forwards this participant's discovery announcements to the static peers (see the module
/// documentation). Stops when dropped.
pub struct PeerRelay {
    stop: Arc<AtomicBool>,
    slot: u16,
}

impl PeerRelay {
    /// Binds a free 127.0.0.1 discovery slot, highest first (participants take the lowest
    /// free ids, so both meet only past 12 participants on one machine). Call before the
    /// participant is built, so that its first announcement is already heard.
    pub fn bind(domain: u16) -> std::io::Result<(UdpSocket, u16)> {
        let mut last = None;
        for slot in (0..LOCALHOST_SLOTS).rev() {
            match UdpSocket::bind((Ipv4Addr::LOCALHOST, spdp_unicast_port(domain, slot))) {
                Ok(s) => return Ok((s, slot)),
                Err(e) => last = Some(e),
            }
        }
        Err(last.unwrap_or_else(|| std::io::Error::other("no discovery slot")))
    }

    /// Starts forwarding the announcements of the participant with GUID prefix `prefix`.
    pub fn start(
        socket: UdpSocket,
        slot: u16,
        domain: u16,
        prefix: [u8; 12],
        peers: Vec<Ipv4Addr>,
    ) -> std::io::Result<PeerRelay> {
        socket.set_read_timeout(Some(Duration::from_millis(200)))?;
        let out = UdpSocket::bind((Ipv4Addr::UNSPECIFIED, 0))?;
        let targets: Vec<SocketAddr> = peers
            .iter()
            .flat_map(|p| {
                (0..PEER_PARTICIPANTS)
                    .map(move |pid| SocketAddr::from((*p, spdp_unicast_port(domain, pid))))
            })
            .collect();
        let stop = Arc::new(AtomicBool::new(false));
        let stop2 = Arc::clone(&stop);
        std::thread::Builder::new()
            .name("static-peers".into())
            .spawn(move || relay_loop(&socket, &out, prefix, &targets, &stop2))?;
        Ok(PeerRelay { stop, slot })
    }

    /// The 127.0.0.1 discovery slot the relay listens on.
    pub fn slot(&self) -> u16 {
        self.slot
    }
}

impl Drop for PeerRelay {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
    }
}

/// Whether `datagram` is an RTPS message from the participant with GUID prefix `prefix`.
pub fn is_own_rtps(datagram: &[u8], prefix: &[u8; 12]) -> bool {
    datagram.len() > 20 && &datagram[0..4] == b"RTPS" && &datagram[8..20] == prefix
}

/// How often the relay repeats the last announcement: every second while the suite starts
/// (the first 30 s), then every 5 s (RustDDS announces every 10 s).
pub fn repeat_period(since_start: Duration) -> Duration {
    if since_start < Duration::from_secs(30) {
        Duration::from_secs(1)
    } else {
        Duration::from_secs(5)
    }
}

fn relay_loop(
    socket: &UdpSocket,
    out: &UdpSocket,
    prefix: [u8; 12],
    targets: &[SocketAddr],
    stop: &AtomicBool,
) {
    let mut buf = vec![0u8; 65536];
    let mut failures = 0u64;
    let started = Instant::now();
    // The last announcement, repeated more often than RustDDS's 10 s (announcements are
    // best-effort: on a lossy link one in ten seconds makes discovery slow).
    let mut last: Option<(Vec<u8>, Instant)> = None;
    let mut send = |datagram: &[u8]| {
        for t in targets {
            // A peer that is down or unreachable (ICMP errors, no route) is normal: the next
            // announcement tries again.
            if out.send_to(datagram, t).is_err() {
                failures += 1;
                if failures == 1 {
                    tracing::debug!("static peers: announcing to {t} failed");
                }
            }
        }
    };
    while !stop.load(Ordering::Relaxed) {
        let received = match socket.recv_from(&mut buf) {
            Ok((n, from)) => Some((n, from)),
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) =>
            {
                None
            }
            Err(e) => {
                tracing::warn!("static peers: receiving announcements failed: {e}");
                std::thread::sleep(Duration::from_millis(200));
                None
            }
        };
        match received {
            Some((n, from)) if from.ip().is_loopback() && is_own_rtps(&buf[..n], &prefix) => {
                send(&buf[..n]);
                last = Some((buf[..n].to_vec(), Instant::now()));
            }
            Some(_) => {}
            None => {
                if let Some((d, at)) = &mut last {
                    if at.elapsed() >= repeat_period(started.elapsed()) {
                        send(d);
                        *at = Instant::now();
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashMap;

    fn disc(vars: &[(&str, &str)], force: bool) -> Result<Discovery, DiscoveryError> {
        let m: HashMap<String, String> = vars
            .iter()
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .collect();
        Discovery::from_vars(
            |k| m.get(k).cloned(),
            force,
            |name| match name {
                "peer.example" => Ok(Ipv4Addr::new(198, 18, 0, 9)),
                _ => Err(ResolveError::Lookup(std::io::Error::other("unknown host"))),
            },
        )
    }

    #[test]
    fn defaults_and_ranges() {
        let d = disc(&[], false).unwrap();
        assert_eq!((d.range, d.static_peers.len()), (Range::Subnet, 0));
        assert!(d.warnings.is_empty());
        for (v, r) in [
            ("SUBNET", Range::Subnet),
            ("LOCALHOST", Range::Localhost),
            ("OFF", Range::Off),
            ("SYSTEM_DEFAULT", Range::SystemDefault),
            ("", Range::Subnet),
        ] {
            let d = disc(&[("ROS_AUTOMATIC_DISCOVERY_RANGE", v)], false).unwrap();
            assert_eq!(d.range, r, "{v}");
            assert!(d.warnings.is_empty());
        }
        assert_eq!(disc(&[], true).unwrap().range, Range::Localhost);
        assert_eq!(
            disc(&[("RLSHAP_LOOPBACK", "1")], false).unwrap().range,
            Range::Localhost
        );
        assert_eq!(
            disc(
                &[
                    ("RLSHAP_LOOPBACK", "1"),
                    ("ROS_AUTOMATIC_DISCOVERY_RANGE", "SUBNET")
                ],
                false
            )
            .unwrap()
            .range,
            Range::Subnet
        );
    }

    #[test]
    fn invalid_values_are_errors_naming_the_variable() {
        for (k, v) in [
            ("ROS_AUTOMATIC_DISCOVERY_RANGE", "subnet"),
            ("ROS_AUTOMATIC_DISCOVERY_RANGE", "2"),
            ("ROS_LOCALHOST_ONLY", "yes"),
            ("ROS_STATIC_PEERS", "198.18.0.1;nowhere.invalid"),
            ("ROS_STATIC_PEERS", "fe80::1"),
            ("ROS_STATIC_PEERS", "198.18.0.0/24"),
            ("ROS_STATIC_PEERS", "198.18.0.1:7410"),
            ("ROS_STATIC_PEERS", "239.255.0.1"),
            ("RLSHAP_LOOPBACK", "true"),
        ] {
            let e = disc(&[(k, v)], false).unwrap_err().to_string();
            assert!(e.contains(k), "{k}={v}: {e}");
        }
        let e = disc(&[("ROS_STATIC_PEERS", "nowhere.invalid")], false)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("'nowhere.invalid'") && e.contains("resolved"),
            "{e}"
        );
    }

    #[test]
    fn static_peers_parse_resolve_and_apply_only_where_rmw_applies_them() {
        let d = disc(
            &[(
                "ROS_STATIC_PEERS",
                " 198.18.0.2 ; peer.example;;198.18.0.2;",
            )],
            false,
        )
        .unwrap();
        assert_eq!(
            d.static_peers,
            vec![Ipv4Addr::new(198, 18, 0, 2), Ipv4Addr::new(198, 18, 0, 9)]
        );
        assert_eq!(d.describe(), "SUBNET + static peers 198.18.0.2;198.18.0.9");
        let d = disc(
            &[
                ("ROS_STATIC_PEERS", "198.18.0.2"),
                ("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST"),
            ],
            false,
        )
        .unwrap();
        assert_eq!((d.range, d.static_peers.len()), (Range::Localhost, 1));
        for range in ["OFF", "SYSTEM_DEFAULT"] {
            let d = disc(
                &[
                    ("ROS_STATIC_PEERS", "198.18.0.2"),
                    ("ROS_AUTOMATIC_DISCOVERY_RANGE", range),
                ],
                false,
            )
            .unwrap();
            assert!(d.static_peers.is_empty());
            assert!(d.warnings[0].contains("ROS_STATIC_PEERS will be ignored"));
        }
    }

    #[test]
    fn localhost_only_is_honoured_with_a_deprecation_warning() {
        let d = disc(
            &[
                ("ROS_LOCALHOST_ONLY", "1"),
                ("ROS_STATIC_PEERS", "198.18.0.2"),
                ("ROS_AUTOMATIC_DISCOVERY_RANGE", "SUBNET"),
            ],
            false,
        )
        .unwrap();
        assert_eq!((d.range, d.static_peers.len()), (Range::Localhost, 0));
        assert!(d.warnings[0].contains("deprecated"));
        assert!(d.warnings[1].contains("ignored"));
        let d = disc(&[("ROS_LOCALHOST_ONLY", "0")], false).unwrap();
        assert_eq!(d.range, Range::Subnet);
        assert!(d.warnings[0].contains("deprecated"));
    }

    #[test]
    fn own_rtps_messages_are_recognized_by_guid_prefix() {
        let prefix = [7u8; 12];
        let mut msg = b"RTPS\x02\x04\x01\x0f".to_vec();
        msg.extend_from_slice(&prefix);
        msg.extend_from_slice(&[0x15, 0x05, 0, 0]);
        assert!(is_own_rtps(&msg, &prefix));
        assert!(!is_own_rtps(&msg, &[8u8; 12]));
        assert!(!is_own_rtps(&msg[..20], &prefix));
        assert_eq!(spdp_unicast_port(0, 0), 7410);
        assert_eq!(spdp_unicast_port(1, 2), 7664);
    }
}
