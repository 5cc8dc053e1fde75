//! Service (topic) names of the graph, built in this one place.
//!
//! Names are the same in every graph; graphs are kept apart by their iceoryx2 domain (a
//! per-run configuration prefix), not by their service names.

use iceoryx2::prelude::ZeroCopySend;

use crate::messages::*;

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

macro_rules! services {
    ($($konst:ident = $name:literal, $ty:ty, $publisher:literal;)*) => {
        $(
            #[doc = concat!("`", $name, "`: [`", stringify!($ty), "`], published by the ", $publisher, ".")]
            pub const $konst: &str = $name;
        )*
        /// Every service of the graph.
        pub static ALL: std::sync::LazyLock<Vec<ServiceSpec>> = std::sync::LazyLock::new(|| vec![
            $(ServiceSpec { name: $name, type_name: type_name::<$ty>(), publisher: $publisher },)*
        ]);
    };
}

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
    BENCH_PING = "aware/bench/ping", BenchPingMsg, "latency benchmark";
    BENCH_PONG = "aware/bench/pong", BenchPongMsg, "latency benchmark's echo";
}

/// The service with `name`, if the graph has one.
pub fn find(name: &str) -> Option<ServiceSpec> {
    ALL.iter().copied().find(|s| s.name == name)
}
