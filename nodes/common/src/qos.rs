use ros2_client::qos::{Durability, History, QosProfile, Reliability, WhenFull};
use std::time::Duration;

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
