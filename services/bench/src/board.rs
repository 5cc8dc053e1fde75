//! The benchmark's load: a board that presses one colour at a fixed rate once the episode runs
//! (`service = "bench-board"`). The colour should be one that is no transition anywhere, so
//! that every press is a mistake and the episode never ends.

use std::time::{Duration, Instant};

use aware_core::task::Colour;
use aware_interfaces::messages::{ButtonInput, ButtonMsg, EventKind};
use aware_interfaces::services::{BOARD_BUTTONS, LAUNCH_CONTROL, TASK_EVENTS, TASK_GRAPH};
use aware_runtime::{
    Exit, Next, Ports, Process, ProcessDef, ProcessError, RuntimeError, ServiceArgs, ServiceFile,
    announce_ready, run_loop,
};

/// The load board in the process table.
pub const PROCESS: ProcessDef =
    ProcessDef::new::<BenchBoard>("bench-board", "presses at a fixed rate (benchmarks)");

/// How many presses, how many per second, and of which colour.
#[derive(Debug, Clone, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct Settings {
    pub events: u64,
    pub rate_hz: f64,
    pub colour: String,
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            events: 10_000,
            rate_hz: 200.0,
            colour: "brown".into(),
        }
    }
}

impl Settings {
    fn colour(&self) -> Result<Colour, String> {
        Colour::from_name(&self.colour).ok_or_else(|| format!("unknown colour {:?}", self.colour))
    }
}

/// The process.
#[derive(Debug)]
pub struct BenchBoard;

impl Process for BenchBoard {
    type Settings = Settings;

    fn ports(_: &ServiceFile<Settings>) -> Ports {
        Ports::default()
            .publishes(BOARD_BUTTONS)
            .needs(TASK_GRAPH)
            .needs(TASK_EVENTS)
            .subscribes(LAUNCH_CONTROL)
    }

    fn validate(config: &ServiceFile<Settings>) -> Result<(), String> {
        config.process.colour().map(|_| ())
    }

    fn run(args: &ServiceArgs, config: ServiceFile<Settings>) -> Result<Exit, ProcessError> {
        Ok(run(args, &config.process)?)
    }
}

/// Waits for the episode to run, presses, then sleeps until stopped.
pub fn run(args: &ServiceArgs, settings: &Settings) -> Result<Exit, RuntimeError> {
    let colour = settings.colour().map_err(|what| args.config_error(what))?;
    let clock = args.clock();
    let rt = args.runtime()?;
    let events = rt.subscriber(TASK_EVENTS)?;
    let buttons = rt.publisher(BOARD_BUTTONS)?;
    let _ready = announce_ready(&rt)?;
    let period = Duration::from_secs_f64(1.0 / settings.rate_hz.max(0.001));
    // Wait for the episode to run, then stop listening: the load generator must not add a
    // process to wake for every event it causes.
    let mut running = false;
    let exit = run_loop(&[events.listener()], || {
        events.drain(|e| running |= e.event_kind() == Ok(EventKind::PreviewEnd))?;
        Ok(if running {
            Next::Stop
        } else {
            Next::Wait(None)
        })
    })?;
    if exit == Exit::Signal {
        return Ok(exit);
    }
    drop(events);
    // The presses, paced by the clock (this is the human, not the graph under test).
    let mut next = Instant::now();
    for sent in 0..settings.events {
        std::thread::sleep(next.saturating_duration_since(Instant::now()));
        let press = ButtonMsg::new(sent, clock.now_ns(), ButtonInput::Press(colour));
        buttons.send(press)?;
        next += period;
    }
    // Then sleep until stopped (the control service carries nothing for the board).
    let control = rt.subscriber(LAUNCH_CONTROL)?;
    run_loop(&[control.listener()], || {
        control.drain(|_| {})?;
        Ok(Next::Wait(None))
    })
}
