//! The benchmark's own messages and topics: a ping and its pong, for the floor measurement.
//! They are not part of a session (nothing in the graph publishes them, and recordings do not
//! carry them), so they live here rather than in `aware_interfaces`.

use aware_interfaces::services::Topic;
use iceoryx2::prelude::ZeroCopySend;

/// A ping of the floor measurement: its number and when it was sent (CLOCK_MONOTONIC ns).
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("aware.BenchPing.v1")]
#[repr(C)]
pub struct BenchPingMsg {
    pub seq: u64,
    pub sent_ns: u64,
}

/// The answer to a [`BenchPingMsg`]: its number and the one-way time it took (ns).
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("aware.BenchPong.v1")]
#[repr(C)]
pub struct BenchPongMsg {
    pub seq: u64,
    pub sent_ns: u64,
}

/// The floor's pings.
pub const BENCH_PING: Topic<BenchPingMsg> = Topic::new("aware/bench/ping");
/// The echo's answers.
pub const BENCH_PONG: Topic<BenchPongMsg> = Topic::new("aware/bench/pong");
