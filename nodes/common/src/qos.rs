//! QoS of the suite's topics: the offered profiles (`--qos-*` flags, ROS defaults) and the
//! deeper history every reader of this suite uses, so that reliable delivery holds on a
//! lossy network.

use ros2_client::qos::{Durability, History, QosProfile, Reliability, WhenFull};
use std::time::Duration;

/// History depth of every reader in the suite (keep-last), whatever depth the topic offers.
///
/// A RustDDS reliable writer keeps every sample not yet acknowledged by all reliable readers,
/// up to its send window of 8192 samples (`DEFAULT_WRITER_MAX_SAMPLES`), whatever its history
/// depth. A reliable reader withholds every sample after a lost one until the lost one is
/// repaired, then releases them all at once; a keep-last reader shallower than that burst
/// silently drops the oldest (RustDDS reports no SAMPLE_LOST). With 40 % packet loss a
/// repair takes hundreds of milliseconds, during which a lockstep run produces dozens of
/// steps: a depth-10 reader lost most of them. At the writer's window, no burst a reliable
/// writer can produce is cut.
pub const READER_DEPTH: usize = 8192;

/// The reader side of `offered`: same reliability and durability, keep-last
/// `max(depth, READER_DEPTH)` (see [`READER_DEPTH`]).
pub fn reader(offered: &QosProfile) -> QosProfile {
    let depth = match offered.history {
        History::KeepLast { depth } => depth.max(READER_DEPTH),
        History::KeepAll => return offered.clone(),
    };
    offered.clone().history(History::KeepLast { depth })
}

/// QoS options of a node's topics (ROS defaults: reliable, volatile, keep-last 10).
#[derive(Debug, Clone, clap::Args)]
pub struct QosArgs {
    /// History depth of the suite's topics.
    #[arg(long, default_value_t = 10, value_parser = clap::value_parser!(u32).range(1..=10000))]
    pub qos_depth: u32,
    /// Reliability of the suite's topics.
    #[arg(long, value_enum, default_value_t = QosReliability::Reliable)]
    pub qos_reliability: QosReliability,
    /// Durability of the suite's topics.
    #[arg(long, value_enum, default_value_t = QosDurability::Volatile)]
    pub qos_durability: QosDurability,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum QosReliability {
    Reliable,
    BestEffort,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum QosDurability {
    Volatile,
    TransientLocal,
}

impl Default for QosArgs {
    fn default() -> Self {
        QosArgs {
            qos_depth: 10,
            qos_reliability: QosReliability::Reliable,
            qos_durability: QosDurability::Volatile,
        }
    }
}

impl QosArgs {
    pub fn profile(&self) -> QosProfile {
        let reliability = match self.qos_reliability {
            QosReliability::Reliable => Reliability::Reliable {
                when_full: WhenFull::Wait(Duration::from_millis(100)),
            },
            QosReliability::BestEffort => Reliability::BestEffort,
        };
        let durability = match self.qos_durability {
            QosDurability::Volatile => Durability::Volatile,
            QosDurability::TransientLocal => Durability::TransientLocal,
        };
        QosProfile::default()
            .reliability(reliability)
            .durability(durability)
            .history(History::KeepLast {
                depth: self.qos_depth as usize,
            })
    }
}

/// `/clock`: reliable, volatile, keep-last 1 (as simulators publish it).
pub fn clock_profile() -> QosProfile {
    QosProfile::default()
        .reliability(Reliability::Reliable {
            when_full: WhenFull::Wait(Duration::from_millis(20)),
        })
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth: 1 })
}

/// `/diagnostics`: reliable, volatile, keep-last 10 (ROS default).
pub fn diagnostics_profile() -> QosProfile {
    QosArgs::default().profile()
}
