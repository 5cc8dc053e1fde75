//! Service (topic) names of the graph, built in this one place, each with its message type:
//! a [`Topic`] constant is the name and the payload type together, so that a port is opened
//! with one value (`rt.publisher(TASK_EVENTS)`) and cannot pair a name with another type.
//!
//! Names are the same in every graph; graphs are kept apart by their iceoryx2 domain (a
//! per-run configuration prefix), not by their service names.

use std::fmt::Debug;
use std::marker::PhantomData;

use iceoryx2::prelude::ZeroCopySend;
use serde::Serialize;
use serde::de::DeserializeOwned;

use crate::messages::*;

/// A publish-subscribe service: its name and, in the type, the message it carries.
pub struct Topic<T> {
    name: &'static str,
    message: PhantomData<fn() -> T>,
}

impl<T> Topic<T> {
    /// The topic `name` carrying `T` (the graph's own are the constants of this module).
    pub const fn new(name: &'static str) -> Topic<T> {
        Topic {
            name,
            message: PhantomData,
        }
    }

    /// The iceoryx2 service name.
    pub const fn name(self) -> &'static str {
        self.name
    }
}

// By hand: derived impls would ask the same of `T`.
impl<T> Clone for Topic<T> {
    fn clone(&self) -> Self {
        *self
    }
}

impl<T> Copy for Topic<T> {}

impl<T> Debug for Topic<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_tuple("Topic").field(&self.name).finish()
    }
}

impl<T> std::fmt::Display for Topic<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name)
    }
}

/// A publish-subscribe service of the graph and the message type it carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ServiceSpec {
    /// The iceoryx2 service name.
    pub name: &'static str,
    /// The message type name with its version (as in `#[type_name]`).
    pub type_name: &'static str,
    /// Who publishes it.
    pub publisher: &'static str,
}

fn type_name<T: ZeroCopySend>() -> &'static str {
    // SAFETY: the derived type_name returns the literal of #[type_name]; no invariant to keep.
    #[allow(unsafe_code)]
    unsafe {
        <T as ZeroCopySend>::type_name()
    }
}

/// A message type of the graph, as the recorder and the player handle it without knowing it.
pub trait Message:
    ZeroCopySend
    + Debug
    + Clone
    + Serialize
    + DeserializeOwned
    + schemars::JsonSchema
    + crate::named::Named
    + Send
    + 'static
{
    /// The sequence number and the experiment time (ns) the message carries, if it has them.
    fn stamp(&self) -> Stamp;

    /// Moves every point in experiment time the message carries by `by_ns` (durations stay):
    /// what a bridge does to a message from a machine whose experiment clock is `by_ns`
    /// behind this one's. Saturates at zero.
    fn shift_clock(&mut self, by_ns: i64);
}

fn shifted(t_ns: u64, by_ns: i64) -> u64 {
    t_ns.saturating_add_signed(by_ns)
}

/// Where a message sits in its publisher's stream.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Stamp {
    /// A counter that goes up by one per message of the service (a gap means a loss).
    pub seq: Option<u64>,
    pub t_ns: Option<u64>,
}

/// Code that is generic over the message type of a service (see [`visit`]).
pub trait TopicVisitor {
    type Output;
    fn visit<T: Message>(&mut self, spec: ServiceSpec) -> Self::Output;
}

macro_rules! services {
    ($($konst:ident = $name:literal, $ty:ty, $publisher:literal;)*) => {
        $(
            #[doc = concat!("`", $name, "`: [`", stringify!($ty), "`], published by the ", $publisher, ".")]
            pub const $konst: Topic<$ty> = Topic::new($name);
        )*
        /// Every service of the graph.
        pub static ALL: std::sync::LazyLock<Vec<ServiceSpec>> = std::sync::LazyLock::new(|| vec![
            $(ServiceSpec { name: $name, type_name: type_name::<$ty>(), publisher: $publisher },)*
        ]);
        /// Calls `v` with the message type of the service `name` (None: no such service).
        pub fn visit<V: TopicVisitor>(name: &str, v: &mut V) -> Option<V::Output> {
            let spec = find(name)?;
            match name {
                $($name => Some(v.visit::<$ty>(spec)),)*
                _ => None,
            }
        }
    };
}

macro_rules! stamped {
    ($($ty:ty: $seq:ident, $t:ident $(, $more:ident)*;)*) => {
        $(impl Message for $ty {
            fn stamp(&self) -> Stamp {
                Stamp { seq: Some(self.$seq), t_ns: Some(self.$t) }
            }
            fn shift_clock(&mut self, by_ns: i64) {
                self.$t = shifted(self.$t, by_ns);
                // An optional point: 0 means none.
                $(if self.$more != 0 { self.$more = shifted(self.$more, by_ns); })*
            }
        })*
    };
}

macro_rules! timed {
    ($($ty:ty: $t:ident;)*) => {
        $(impl Message for $ty {
            fn stamp(&self) -> Stamp {
                Stamp { seq: None, t_ns: Some(self.$t) }
            }
            fn shift_clock(&mut self, by_ns: i64) {
                self.$t = shifted(self.$t, by_ns);
            }
        })*
    };
}

macro_rules! unstamped {
    ($($ty:ty),*) => {
        $(impl Message for $ty {
            fn stamp(&self) -> Stamp {
                Stamp::default()
            }
            fn shift_clock(&mut self, _: i64) {}
        })*
    };
}

// Every point in experiment time of a message is listed here (its stamp's time first), so
// that a bridge can move them all; a duration is not a point.
stamped! {
    TaskEventMsg: seq, t_ns, input_ns;
    ButtonMsg: seq, t_ns;
    RobotMotionMsg: seq, t_ns;
    BeliefEstimateMsg: seq, t_ns;
    ActionPredictionMsg: seq, t_ns;
    SaAssessmentMsg: seq, t_ns;
    ExperimenterMsg: seq, t_ns;
}
// A screen's `seq` is the event it follows: several events may share one screen.
// So is an intervention's: the event it followed.
timed! {
    ScreenMsg: t_ns;
    InterventionMsg: t_ns;
}
unstamped!(TaskGraphMsg, ControlMsg, ReadyMsg);

services! {
    TASK_GRAPH = "aware/task/graph", TaskGraphMsg, "task server";
    TASK_EVENTS = "aware/task/events", TaskEventMsg, "task server";
    SCREEN = "aware/task/screen", ScreenMsg, "task server";
    BOARD_BUTTONS = "aware/board/buttons", ButtonMsg, "board I/O";
    ARM_MOTION = "aware/arm/motion", RobotMotionMsg, "arm motion";
    BELIEF_ESTIMATE = "aware/belief/estimate", BeliefEstimateMsg, "belief filter";
    BELIEF_PREDICTION = "aware/belief/prediction", ActionPredictionMsg, "belief filter";
    SA_ASSESSMENT = "aware/sa/assessment", SaAssessmentMsg, "SA arbiter";
    SA_INTERVENTION = "aware/sa/intervention", InterventionMsg, "SA arbiter";
    LAUNCH_CONTROL = "aware/launch/control", ControlMsg, "launcher and task server";
    LAUNCH_READY = "aware/launch/ready", ReadyMsg, "every process";
    EXPERIMENTER = "aware/experimenter/command", ExperimenterMsg, "experimenter's monitor";
}

/// The service with `name`, if the graph has one.
pub fn find(name: &str) -> Option<ServiceSpec> {
    ALL.iter().copied().find(|s| s.name == name)
}

/// What the launcher of a running graph leaves in its domain for a tool that joins it later
/// (`aware record --domain D`): who launched it, its experiment clock (the origin on
/// `CLOCK_MONOTONIC` and the speed, as every process of the graph has them) and the
/// experiment it runs. Written once the clock is set; removed with the domain.
#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
pub struct GraphFacts {
    pub launcher_pid: u32,
    pub origin_ns: u64,
    pub speed: f64,
    /// The experiment (`[experiment]` of the launch file, resolved), as JSON.
    pub experiment: Option<serde_json::Value>,
}
