//! Raw subscriptions: samples kept as the CDR bytes that arrived (for the recorder), with
//! their source timestamp.

use anyhow::{anyhow, Result};
use ros2_client::dds::rustdds::{
    self, mio1, no_key, DomainParticipant, QosPolicies, RepresentationIdentifier, TopicKind,
};
use ros2_client::qos::QosProfile;

/// A payload as received: encapsulation header + CDR data.
#[derive(Debug, Clone, PartialEq)]
pub struct Raw(pub Vec<u8>);

#[derive(Debug, thiserror::Error)]
#[error("unsupported data representation")]
pub struct RawError;

/// Keeps the bytes instead of deserializing them.
pub struct RawAdapter;

const ENCODINGS: [RepresentationIdentifier; 4] = [
    RepresentationIdentifier::CDR_LE,
    RepresentationIdentifier::CDR_BE,
    RepresentationIdentifier::PL_CDR_LE,
    RepresentationIdentifier::PL_CDR_BE,
];

impl no_key::DeserializerAdapter<Raw> for RawAdapter {
    type Error = RawError;
    type Decoded = Raw;
    fn supported_encodings() -> &'static [RepresentationIdentifier] {
        &ENCODINGS
    }
    fn transform_decoded(decoded: Raw) -> Raw {
        decoded
    }
}

#[derive(Clone)]
pub struct RawDecoder;

impl<'de> no_key::Decode<'de, Raw> for RawDecoder {
    type Error = RawError;
    fn decode_bytes(
        self,
        input: &'de [u8],
        encoding: RepresentationIdentifier,
    ) -> Result<Raw, RawError> {
        let id: [u8; 2] = if encoding == RepresentationIdentifier::CDR_LE {
            [0, 1]
        } else if encoding == RepresentationIdentifier::CDR_BE {
            [0, 0]
        } else if encoding == RepresentationIdentifier::PL_CDR_LE {
            [0, 3]
        } else if encoding == RepresentationIdentifier::PL_CDR_BE {
            [0, 2]
        } else {
            return Err(RawError);
        };
        let mut v = Vec::with_capacity(input.len() + 4);
        v.extend_from_slice(&id);
        v.extend_from_slice(&[0, 0]);
        v.extend_from_slice(input);
        Ok(Raw(v))
    }
}

impl no_key::DefaultDecoder<Raw> for RawAdapter {
    type Decoder = RawDecoder;
    const DECODER: RawDecoder = RawDecoder;
}

/// A raw reader on one ROS topic.
pub struct RawSub {
    pub topic: String,
    pub type_name: String,
    reader: no_key::SimpleDataReader<Raw, RawAdapter>,
    _subscriber: rustdds::Subscriber,
    /// Matched writers, from the reader's SubscriptionMatched statuses.
    writers: std::collections::BTreeSet<rustdds::GUID>,
}

/// One raw sample: payload, receive time and source time (ns since the epoch).
pub struct RawSample {
    pub data: Vec<u8>,
    pub source_time_ns: Option<u64>,
}

fn ticks_to_ns(t: rustdds::Timestamp) -> u64 {
    let ticks = t.to_ticks();
    (ticks >> 32) * 1_000_000_000 + (((ticks & 0xffff_ffff) * 1_000_000_000) >> 32)
}

impl RawSub {
    /// `topic` is the ROS name (`/longicontrol/vehicle_state`), `type_name` the ROS type
    /// (`pkg/msg/Name`).
    pub fn new(
        dp: &DomainParticipant,
        topic: &str,
        type_name: &str,
        qos: &QosProfile,
    ) -> Result<RawSub> {
        let qos: QosPolicies = qos.into();
        let mut parts = type_name.split('/');
        let (pkg, name) = match (parts.next(), parts.next(), parts.next()) {
            (Some(p), Some("msg"), Some(n)) => (p, n),
            _ => return Err(anyhow!("type '{type_name}' must look like pkg/msg/Name")),
        };
        let dds_topic = format!("rt{topic}");
        let dds_type = format!("{pkg}::msg::dds_::{name}_");
        let t = dp
            .create_topic(dds_topic, dds_type, &qos, TopicKind::NoKey)
            .map_err(|e| anyhow!("topic {topic}: {e:?}"))?;
        let subscriber = dp
            .create_subscriber(&qos)
            .map_err(|e| anyhow!("subscriber: {e:?}"))?;
        let reader = subscriber
            .create_simple_datareader_no_key::<Raw, RawAdapter>(&t, None)
            .map_err(|e| anyhow!("reader on {topic}: {e:?}"))?;
        Ok(RawSub {
            topic: topic.into(),
            type_name: type_name.into(),
            reader,
            _subscriber: subscriber,
            writers: Default::default(),
        })
    }

    /// Every sample available now.
    pub fn drain(&self) -> Vec<RawSample> {
        self.reader.drain_read_notifications();
        let mut out = Vec::new();
        loop {
            match self.reader.try_take_one() {
                Ok(Some(dcc)) => {
                    let source_time_ns = dcc.source_timestamp().map(ticks_to_ns);
                    out.push(RawSample {
                        data: dcc.into_value().0,
                        source_time_ns,
                    });
                }
                Ok(None) => break,
                Err(e) => {
                    tracing::warn!(topic = %self.topic, "raw read failed: {e:?}");
                    break;
                }
            }
        }
        out
    }

    /// Matched writers not in participant `own` (the recorder's own node), after reading the
    /// reader's match statuses. A writer leaves when its node exits cleanly (an endpoint
    /// dispose) or when its participant's lease runs out.
    pub fn remote_writers(&mut self, own: &DomainParticipant) -> usize {
        use rustdds::{DataReaderStatus, RTPSEntity, StatusEvented};
        while let Some(st) = self.reader.try_recv_status() {
            if let DataReaderStatus::SubscriptionMatched {
                current, writer, ..
            } = st
            {
                if current.count_change() > 0 {
                    self.writers.insert(writer);
                } else if current.count_change() < 0 {
                    self.writers.remove(&writer);
                }
            }
        }
        let own = own.guid().prefix;
        self.writers.iter().filter(|w| w.prefix != own).count()
    }

    pub fn register(&mut self, poll: &mio1::Poll, token: usize) -> Result<()> {
        poll.registry()
            .register(
                &mut self.reader,
                mio1::Token(token),
                mio1::Interest::READABLE,
            )
            .map_err(|e| anyhow!("registering {}: {e}", self.topic))
    }
}
