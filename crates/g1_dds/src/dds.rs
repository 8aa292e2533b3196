//! A DDS participant on one network interface, with the G1's topics.
//!
//! Readers are best-effort and writers reliable (with a keep-last history),
//! the SDK's defaults: a best-effort reader matches any writer, a reliable
//! writer any reader, so both sides meet whatever the peer chose.

use crate::error::{DdsError, Result};
use crate::idl;
use rustdds::no_key::{DataReader, DataWriter};
use rustdds::policy::{History, Reliability};
use rustdds::{
    CDRDeserializerAdapter, CDRSerializerAdapter, DomainParticipant, DomainParticipantBuilder,
    QosPolicies, QosPolicyBuilder, TopicKind,
};
use serde::{de::DeserializeOwned, Serialize};
use std::net::IpAddr;

/// A typed reader of one topic.
pub type Reader<T> = DataReader<T, CDRDeserializerAdapter<T>>;
/// A typed writer of one topic.
pub type Writer<T> = DataWriter<T, CDRSerializerAdapter<T>>;

/// The addresses of a network interface, by name (`lo`, `eth0`, `enp3s0`).
pub fn interface_addresses(name: &str) -> Result<Vec<IpAddr>> {
    let interfaces = netdev::get_interfaces();
    let Some(found) = interfaces.iter().find(|i| i.name == name) else {
        let mut names: Vec<_> = interfaces.iter().map(|i| i.name.clone()).collect();
        names.sort();
        return Err(DdsError::Interface {
            name: name.into(),
            why: format!("no such interface (this machine has: {})", names.join(", ")),
        });
    };
    let addrs: Vec<IpAddr> = found
        .ipv4
        .iter()
        .map(|n| IpAddr::V4(n.addr()))
        .chain(found.ipv6.iter().map(|n| IpAddr::V6(n.addr())))
        .collect();
    if addrs.is_empty() {
        return Err(DdsError::Interface {
            name: name.into(),
            why: "it has no IP address".into(),
        });
    }
    Ok(addrs)
}

/// One participant on a domain, restricted to an interface.
pub struct Link {
    participant: DomainParticipant,
    domain: u16,
    interface: String,
}

impl Link {
    /// Joins `domain` on the interface named `interface`.
    pub fn open(domain: u16, interface: &str) -> Result<Self> {
        let addrs = interface_addresses(interface)?;
        // DDS maps domain ids to UDP ports: 232 is the highest that fits.
        if domain > 232 {
            return Err(DdsError::Domain(domain));
        }
        let participant = DomainParticipantBuilder::new(domain)
            .with_only_networks(addrs)
            .build()
            .map_err(|e| DdsError::Dds(format!("joining domain {domain} via {interface}: {e}")))?;
        Ok(Self {
            participant,
            domain,
            interface: interface.into(),
        })
    }

    /// The domain id.
    pub fn domain(&self) -> u16 {
        self.domain
    }

    /// The interface name.
    pub fn interface(&self) -> &str {
        &self.interface
    }

    fn qos(reliable: bool, depth: i32) -> QosPolicies {
        let reliability = if reliable {
            Reliability::Reliable {
                max_blocking_time: rustdds::Duration::from_millis(1),
            }
        } else {
            Reliability::BestEffort
        };
        QosPolicyBuilder::new()
            .reliability(reliability)
            .history(History::KeepLast { depth })
            .build()
    }

    fn topic(&self, name: &str, type_name: &str, qos: &QosPolicies) -> Result<rustdds::Topic> {
        self.participant
            .create_topic(name.into(), type_name.into(), qos, TopicKind::NoKey)
            .map_err(|e| DdsError::Dds(format!("topic {name}: {e}")))
    }

    /// A best-effort reader keeping the newest `depth` samples.
    pub fn reader<T: DeserializeOwned + 'static>(
        &self,
        topic: &str,
        type_name: &str,
        depth: i32,
    ) -> Result<Reader<T>> {
        let qos = Self::qos(false, depth);
        let t = self.topic(topic, type_name, &qos)?;
        let sub = self
            .participant
            .create_subscriber(&qos)
            .map_err(|e| DdsError::Dds(format!("subscriber for {topic}: {e}")))?;
        sub.create_datareader_no_key_cdr::<T>(&t, Some(qos))
            .map_err(|e| DdsError::Dds(format!("reader of {topic}: {e}")))
    }

    /// A reliable writer.
    pub fn writer<T: Serialize>(&self, topic: &str, type_name: &str) -> Result<Writer<T>> {
        let qos = Self::qos(true, 1);
        let t = self.topic(topic, type_name, &qos)?;
        let publisher = self
            .participant
            .create_publisher(&qos)
            .map_err(|e| DdsError::Dds(format!("publisher for {topic}: {e}")))?;
        publisher
            .create_datawriter_no_key_cdr::<T>(&t, Some(qos))
            .map_err(|e| DdsError::Dds(format!("writer of {topic}: {e}")))
    }

    /// `rt/lowstate`.
    pub fn low_state_reader(&self) -> Result<Reader<idl::LowState>> {
        self.reader(idl::LOW_STATE_TOPIC, idl::LOW_STATE_TYPE, 64)
    }
    /// `rt/lowstate`, the robot's side.
    pub fn low_state_writer(&self) -> Result<Writer<idl::LowState>> {
        self.writer(idl::LOW_STATE_TOPIC, idl::LOW_STATE_TYPE)
    }
    /// `rt/lowcmd` or `rt/arm_sdk`.
    pub fn low_cmd_writer(&self, topic: &str) -> Result<Writer<idl::LowCmd>> {
        self.writer(topic, idl::LOW_CMD_TYPE)
    }
    /// `rt/lowcmd` or `rt/arm_sdk`, the robot's side.
    pub fn low_cmd_reader(&self, topic: &str) -> Result<Reader<idl::LowCmd>> {
        self.reader(topic, idl::LOW_CMD_TYPE, 64)
    }
    /// `rt/api/sport/request`.
    pub fn sport_writer(&self) -> Result<Writer<idl::Request>> {
        self.writer(idl::SPORT_REQUEST_TOPIC, idl::REQUEST_TYPE)
    }
    /// `rt/api/sport/request`, the robot's side.
    pub fn sport_reader(&self) -> Result<Reader<idl::Request>> {
        self.reader(idl::SPORT_REQUEST_TOPIC, idl::REQUEST_TYPE, 16)
    }
}

/// Takes every waiting sample. A read error (a sample that does not decode:
/// a peer with another layout, or a damaged packet) is counted in `bad` and
/// ends this drain, so an error that repeats cannot hold the caller in a
/// loop; the next call takes the rest.
pub fn drain<T: DeserializeOwned + 'static>(
    reader: &mut Reader<T>,
    bad: &mut u64,
    mut each: impl FnMut(T),
) {
    loop {
        match reader.take_next_sample() {
            Ok(Some(s)) => each(s.into_value()),
            Ok(None) => return,
            Err(_) => {
                *bad += 1;
                return;
            }
        }
    }
}

/// Writes one sample; a full send buffer is an error the caller reports.
pub fn write<T: Serialize + std::fmt::Debug>(
    writer: &Writer<T>,
    value: T,
    topic: &str,
) -> Result<()> {
    writer
        .write(value, None)
        .map_err(|e| DdsError::Dds(format!("writing {topic}: {e:?}")))
}
