//! The one table of the built-in processes: what a launch file may name as `service = "..."`,
//! what `aware service NAME` runs, and what `--replace` and `--record` put into a graph.
//! Adding a process is its crate and one line here.

use aware_runtime::ProcessDef;

pub const PROCESSES: &[&ProcessDef] = &[
    &aware_task_server::PROCESS,
    &aware_board::PROCESS,
    &aware_arm::PROCESS,
    &aware_belief::PROCESS,
    &aware_arbiter::PROCESS,
    &aware_recorder::record::PROCESS,
    &aware_recorder::play::PROCESS,
    &aware_foxglove::PROCESS,
    &aware_zenoh::PROCESS,
    &aware_bench::board::PROCESS,
];
