//! Typed iceoryx2 ports behind one object type, so that the recorder and the player handle
//! every service the same way: the type is chosen once, by the service's name, through
//! `aware_interfaces::services::visit`.

use aware_interfaces::codec;
use aware_interfaces::services::{self, Message, ServiceSpec, Stamp, Topic, TopicVisitor};
use aware_runtime::{Pub, Runtime, RuntimeError, Sub};
use iceoryx2::port::listener::Listener;
use iceoryx2::prelude::ipc;

use crate::file::{RecordingError, Writer};

/// A subscriber that hands out its samples encoded.
pub trait RecordPort {
    fn spec(&self) -> ServiceSpec;
    fn listener(&self) -> &Listener<ipc::Service>;
    /// Calls `f` with each waiting sample's stamp and bytes; returns how many there were.
    fn drain(&self, f: &mut dyn FnMut(Stamp, &[u8])) -> Result<usize, RuntimeError>;
    /// Adds this port's channel to `w`.
    fn add_channel(&self, w: &mut Writer) -> Result<usize, RecordingError>;
}

/// Drains `tap`, handing `f` each sample's stamp and its bytes as the codec encodes them.
fn drain_encoded<T: Message>(
    spec: ServiceSpec,
    tap: &aware_runtime::Tap<T>,
    f: &mut dyn FnMut(Stamp, &[u8]),
) -> Result<usize, RuntimeError> {
    tap.drain(|m| match codec::encode(m) {
        Ok(bytes) => f(m.stamp(), &bytes),
        // Every message type encodes; a failure is a bug worth a loud line, not a stop.
        Err(e) => tracing::error!(service = spec.name, "cannot encode: {e}"),
    })
}

struct TypedSub<T: Message> {
    spec: ServiceSpec,
    sub: Sub<T>,
}

impl<T: Message> RecordPort for TypedSub<T> {
    fn spec(&self) -> ServiceSpec {
        self.spec
    }
    fn listener(&self) -> &Listener<ipc::Service> {
        self.sub.listener()
    }
    fn drain(&self, f: &mut dyn FnMut(Stamp, &[u8])) -> Result<usize, RuntimeError> {
        drain_encoded(self.spec, self.sub.tap(), f)
    }
    fn add_channel(&self, w: &mut Writer) -> Result<usize, RecordingError> {
        w.add_channel::<T>(self.spec)
    }
}

/// A publisher that takes encoded samples.
pub trait PlayPort {
    fn spec(&self) -> ServiceSpec;
    /// Decodes `bytes` and publishes the message.
    fn send(&self, bytes: &[u8]) -> Result<(), PlayError> {
        self.send_shifted(bytes, 0).map(|_| ())
    }
    /// Decodes `bytes`, moves its points in experiment time by `by_ns`
    /// (`Message::shift_clock`: a bridge's clock offset), publishes it, and says its stamp
    /// as published.
    fn send_shifted(&self, bytes: &[u8], by_ns: i64) -> Result<Stamp, PlayError>;
    /// The control message's kind, if this is the control service and the bytes decode.
    fn control_kind(&self, bytes: &[u8]) -> Option<u8>;
}

/// Why a recorded message could not be played.
#[derive(Debug, thiserror::Error)]
pub enum PlayError {
    #[error("{service}: a recorded message does not decode: {what}")]
    Decode { service: String, what: String },
    #[error(transparent)]
    Runtime(#[from] RuntimeError),
}

struct TypedPub<T: Message> {
    spec: ServiceSpec,
    publisher: Pub<T>,
}

impl<T: Message> PlayPort for TypedPub<T> {
    fn spec(&self) -> ServiceSpec {
        self.spec
    }
    fn send_shifted(&self, bytes: &[u8], by_ns: i64) -> Result<Stamp, PlayError> {
        let mut value: T = codec::decode(bytes).map_err(|e| PlayError::Decode {
            service: self.spec.name.to_string(),
            what: e.to_string(),
        })?;
        if by_ns != 0 {
            value.shift_clock(by_ns);
        }
        let stamp = value.stamp();
        self.publisher.send(value)?;
        Ok(stamp)
    }
    fn control_kind(&self, bytes: &[u8]) -> Option<u8> {
        if self.spec.name != services::LAUNCH_CONTROL.name() {
            return None;
        }
        codec::decode::<aware_interfaces::messages::ControlMsg>(bytes)
            .ok()
            .map(|c| c.kind)
    }
}

/// A subscriber that nobody wakes (`aware_runtime::Tap`), read when its owner likes; it
/// hands out its samples encoded.
pub trait TapPort {
    fn spec(&self) -> ServiceSpec;
    /// Calls `f` with each waiting sample's stamp and bytes; returns how many there were.
    fn drain(&self, f: &mut dyn FnMut(Stamp, &[u8])) -> Result<usize, RuntimeError>;
}

struct TypedTap<T: Message> {
    spec: ServiceSpec,
    tap: aware_runtime::Tap<T>,
}

impl<T: Message> TapPort for TypedTap<T> {
    fn spec(&self) -> ServiceSpec {
        self.spec
    }
    fn drain(&self, f: &mut dyn FnMut(Stamp, &[u8])) -> Result<usize, RuntimeError> {
        drain_encoded(self.spec, &self.tap, f)
    }
}

struct OpenTap<'a>(&'a Runtime);

impl TopicVisitor for OpenTap<'_> {
    type Output = Result<Box<dyn TapPort>, RuntimeError>;
    fn visit<T: Message>(&mut self, spec: ServiceSpec) -> Self::Output {
        Ok(Box::new(TypedTap::<T> {
            spec,
            tap: self.0.tap(Topic::<T>::new(spec.name))?,
        }))
    }
}

/// A tap (a subscriber nobody wakes) on the service `name`.
pub fn tap(rt: &Runtime, name: &str) -> Result<Box<dyn TapPort>, RuntimeError> {
    services::visit(name, &mut OpenTap(rt)).unwrap_or_else(|| Err(unknown(name)))
}

struct OpenSub<'a>(&'a Runtime);

impl TopicVisitor for OpenSub<'_> {
    type Output = Result<Box<dyn RecordPort>, RuntimeError>;
    fn visit<T: Message>(&mut self, spec: ServiceSpec) -> Self::Output {
        Ok(Box::new(TypedSub::<T> {
            spec,
            sub: self.0.subscriber(Topic::<T>::new(spec.name))?,
        }))
    }
}

struct OpenPub<'a>(&'a Runtime);

impl TopicVisitor for OpenPub<'_> {
    type Output = Result<Box<dyn PlayPort>, RuntimeError>;
    fn visit<T: Message>(&mut self, spec: ServiceSpec) -> Self::Output {
        Ok(Box::new(TypedPub::<T> {
            spec,
            publisher: self.0.publisher(Topic::<T>::new(spec.name))?,
        }))
    }
}

fn unknown(service: &str) -> RuntimeError {
    RuntimeError::Service {
        service: service.to_string(),
        what: "no such service in this build".into(),
    }
}

/// A recording subscriber on the service `name`.
pub fn subscribe(rt: &Runtime, name: &str) -> Result<Box<dyn RecordPort>, RuntimeError> {
    services::visit(name, &mut OpenSub(rt)).unwrap_or_else(|| Err(unknown(name)))
}

/// A playing publisher on the service `name`.
pub fn publish(rt: &Runtime, name: &str) -> Result<Box<dyn PlayPort>, RuntimeError> {
    services::visit(name, &mut OpenPub(rt)).unwrap_or_else(|| Err(unknown(name)))
}

struct Counts<'a>(&'a Runtime);

impl TopicVisitor for Counts<'_> {
    type Output = Result<Option<(usize, usize)>, RuntimeError>;
    fn visit<T: Message>(&mut self, spec: ServiceSpec) -> Self::Output {
        self.0.port_counts(Topic::<T>::new(spec.name))
    }
}

/// The publishers and subscribers of the service `name` now (None: not in this domain).
pub fn port_counts(rt: &Runtime, name: &str) -> Result<Option<(usize, usize)>, RuntimeError> {
    services::visit(name, &mut Counts(rt)).unwrap_or_else(|| Err(unknown(name)))
}

/// Decodes a message into its named form, or (`wire`) the form it travels in.
struct Nodes<'a>(&'a Runtime);

/// Who publishes and who subscribes: each node's name and pid.
pub type PortNodes = (Vec<(String, u32)>, Vec<(String, u32)>);

impl TopicVisitor for Nodes<'_> {
    type Output = Result<Option<PortNodes>, RuntimeError>;
    fn visit<T: Message>(&mut self, spec: ServiceSpec) -> Self::Output {
        self.0.port_nodes(Topic::<T>::new(spec.name))
    }
}

/// The nodes of the publishers and subscribers of the service `name` now (None: not in
/// this domain).
pub fn port_nodes(rt: &Runtime, name: &str) -> Result<Option<PortNodes>, RuntimeError> {
    services::visit(name, &mut Nodes(rt)).unwrap_or_else(|| Err(unknown(name)))
}

struct Inspect<'a> {
    bytes: &'a [u8],
    wire: bool,
}

impl TopicVisitor for Inspect<'_> {
    type Output = Result<(Stamp, serde_json::Value), String>;
    fn visit<T: Message>(&mut self, _spec: ServiceSpec) -> Self::Output {
        let value: T = codec::decode(self.bytes).map_err(|e| e.to_string())?;
        let json = if self.wire {
            serde_json::to_value(&value)
        } else {
            serde_json::to_value(value.named().map_err(|e| e.to_string())?)
        };
        Ok((value.stamp(), json.map_err(|e| e.to_string())?))
    }
}

struct NamedSchema;

impl TopicVisitor for NamedSchema {
    type Output = Vec<u8>;
    fn visit<T: Message>(&mut self, _spec: ServiceSpec) -> Self::Output {
        let schema = schemars::schema_for!(<T as aware_interfaces::named::Named>::View);
        serde_json::to_vec(&schema).unwrap_or_default()
    }
}

/// The JSON Schema of the named form of the service `topic`'s messages (None: no such
/// service in this build).
pub fn named_schema(topic: &str) -> Option<Vec<u8>> {
    services::visit(topic, &mut NamedSchema)
}

struct StampOf<'a>(&'a [u8]);

impl TopicVisitor for StampOf<'_> {
    type Output = Result<Stamp, String>;
    fn visit<T: Message>(&mut self, _spec: ServiceSpec) -> Self::Output {
        let value: T = codec::decode(self.0).map_err(|e| e.to_string())?;
        Ok(value.stamp())
    }
}

/// The stamp of a recorded message of the service `topic` (without its JSON form).
pub fn stamp_of(topic: &str, bytes: &[u8]) -> Result<Stamp, String> {
    services::visit(topic, &mut StampOf(bytes))
        .unwrap_or_else(|| Err(format!("no service {topic} in this build")))
}

/// Decodes a recorded message of the service `topic`: its stamp and its named JSON form
/// (words, not codes: see `aware_interfaces::named`); a code out of range is an error naming
/// its field.
pub fn inspect(topic: &str, bytes: &[u8]) -> Result<(Stamp, serde_json::Value), String> {
    services::visit(topic, &mut Inspect { bytes, wire: false })
        .unwrap_or_else(|| Err(format!("no service {topic} in this build")))
}

/// The same, in the form the message travels in (codes as numbers).
pub fn inspect_wire(topic: &str, bytes: &[u8]) -> Result<(Stamp, serde_json::Value), String> {
    services::visit(topic, &mut Inspect { bytes, wire: true })
        .unwrap_or_else(|| Err(format!("no service {topic} in this build")))
}

/// Whether `topic` matches `pattern`: the exact name, or a prefix ending in `*`.
pub fn matches(pattern: &str, topic: &str) -> bool {
    match pattern.strip_suffix('*') {
        Some(prefix) => topic.starts_with(prefix),
        None => pattern == topic,
    }
}

/// The topics of `all` kept by the include patterns (none: every topic) minus the excludes.
pub fn select<'a>(
    all: impl IntoIterator<Item = &'a str>,
    include: &[String],
    exclude: &[String],
) -> Vec<&'a str> {
    all.into_iter()
        .filter(|t| include.is_empty() || include.iter().any(|p| matches(p, t)))
        .filter(|t| !exclude.iter().any(|p| matches(p, t)))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn patterns_select_topics() {
        let all = ["aware/task/events", "aware/task/graph", "aware/bench/ping"];
        assert_eq!(select(all, &[], &[]).len(), 3);
        assert_eq!(
            select(all, &["aware/task/*".into()], &[]),
            vec!["aware/task/events", "aware/task/graph"]
        );
        assert_eq!(
            select(
                all,
                &[],
                &["aware/bench/*".into(), "aware/task/graph".into()]
            ),
            vec!["aware/task/events"]
        );
        assert!(!matches("aware/task", "aware/task/events"));
    }
}
