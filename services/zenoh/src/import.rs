//! The import side of the bridge: a thread with a node of its own under the process's name
//! (the graph admits the bridge's imports by it), the imports' publishers, and the links to
//! the other sides: their clocks, their recent past when a link comes (back) up, and what
//! happens when one does not come back.

use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::sync::mpsc::{Receiver, RecvTimeoutError, Sender};
use std::time::{Duration, Instant};

use aware_interfaces::codec;
use aware_interfaces::messages::{ButtonInput, ButtonMsg};
use aware_interfaces::named::ButtonJson;
use aware_interfaces::services::BOARD_BUTTONS;
use aware_recorder::ports::{PlayPort, publish};
use aware_runtime::ServiceArgs;
use zenoh::Wait;

use crate::link::{self, Change, ClockFacts, Reading};
use crate::wire::{self, Attachment, Inbound, Verdict};
use crate::{Settings, Shared};

/// What reaches the import thread.
pub(crate) enum Inbox {
    /// A sample of the imported service `index`, as codec bytes or (`json`) named JSON.
    Data {
        index: usize,
        json: bool,
        sample: zenoh::sample::Sample,
    },
    /// A side's token appeared or went away.
    Peer { side: String, up: bool },
}

/// What the import thread works with.
pub(crate) struct ImportCtx {
    pub args: ServiceArgs,
    pub settings: Settings,
    pub imports: Vec<&'static str>,
    pub session: zenoh::Session,
    pub shared: Arc<Shared>,
    pub experiment: String,
}

struct Importer {
    ctx: ImportCtx,
    ports: Vec<Box<dyn PlayPort>>,
    inbound: Inbound,
    /// Sides whose samples are not taken (another experiment or speed), until they come back.
    refused_sides: Vec<String>,
    buttons: Option<usize>,
    json_seq: u64,
    last_button_seq: u64,
    said: u32,
}

/// Runs the import side until the bridge stops; returns what came.
pub(crate) fn run(
    ctx: ImportCtx,
    rx: Receiver<Inbox>,
    ready: Sender<Result<(), String>>,
) -> Inbound {
    let opened = ctx.args.runtime().and_then(|rt| {
        let ports: Vec<Box<dyn PlayPort>> = ctx
            .imports
            .iter()
            .map(|n| publish(&rt, n))
            .collect::<Result<_, _>>()?;
        Ok((rt, ports))
    });
    let (_rt, ports) = match opened {
        Ok(x) => {
            let _ = ready.send(Ok(()));
            x
        }
        Err(e) => {
            let _ = ready.send(Err(e.to_string()));
            return Inbound::default();
        }
    };
    let timeout = Duration::from_millis(ctx.settings.link_timeout_ms);
    // Restarted during a session: the sides it requires may be gone for good.
    if ctx.args.rejoining
        && let Ok(mut links) = ctx.shared.links.lock()
    {
        for side in ctx.settings.required_sides() {
            links.expect(side, Instant::now());
        }
    }
    let mut im = Importer {
        buttons: ctx.imports.iter().position(|n| *n == BOARD_BUTTONS.name()),
        ctx,
        ports,
        inbound: Inbound::default(),
        refused_sides: Vec::new(),
        json_seq: 0,
        last_button_seq: 0,
        said: 0,
    };
    while !im.ctx.shared.stop.load(Ordering::Relaxed) {
        match rx.recv_timeout(Duration::from_millis(50)) {
            Ok(Inbox::Peer { side, up }) => im.on_peer(&side, up, timeout),
            Ok(Inbox::Data {
                index,
                json: true,
                sample,
            }) => im.on_json(index, &sample),
            Ok(Inbox::Data { index, sample, .. }) => {
                let attachment = sample.attachment().map(|a| a.to_bytes().to_vec());
                im.on_binary(
                    index,
                    &sample.encoding().to_string(),
                    attachment.as_deref(),
                    &sample.payload().to_bytes(),
                );
            }
            Err(RecvTimeoutError::Timeout) => {}
            Err(RecvTimeoutError::Disconnected) => break,
        }
        let expired = im
            .ctx
            .shared
            .links
            .lock()
            .map(|mut l| l.expired(timeout, Instant::now()))
            .unwrap_or_default();
        for side in expired {
            if im.required(&side) {
                im.gone(&side, timeout);
            }
        }
    }
    im.inbound
}

impl Importer {
    fn on_peer(&mut self, side: &str, up: bool, timeout: Duration) {
        let change = self
            .ctx
            .shared
            .links
            .lock()
            .map(|mut l| l.seen(side, up, Instant::now()))
            .unwrap_or(Change::Same);
        match change {
            Change::Joined => tracing::info!("zenoh: linked to {side}"),
            Change::Back(gone) => tracing::warn!(
                "zenoh: the link to {side} is back after {:.1} s",
                gone.as_secs_f64()
            ),
            Change::Lost if self.required(side) => tracing::warn!(
                "zenoh: lost the link to {side} (its bridge stopped or the network is down); the session ends if it is not back within {:.1} s",
                timeout.as_secs_f64()
            ),
            Change::Lost => tracing::info!("zenoh: {side} went away"),
            Change::Same => {}
        }
        if up && matches!(change, Change::Joined | Change::Back(_)) && self.clock_of(side).is_some()
        {
            self.catch_up(side);
        }
    }

    /// Whether the session cannot go on without `side`.
    fn required(&self, side: &str) -> bool {
        self.ctx.settings.required_sides().iter().any(|r| r == side)
    }

    /// Takes what `side` kept of the services with a history (the running episode): what
    /// this side may have missed while the link was down; what came already is dropped here
    /// or by the consumers (`EpisodeStream` drops an event that comes again).
    fn catch_up(&mut self, side: &str) {
        let before = self.inbound.taken;
        for index in 0..self.ctx.imports.len() {
            let name = self.ctx.imports[index];
            if wire::kept(name) == 0 {
                continue;
            }
            let key = wire::history_key(&self.ctx.settings.site, side, name);
            let replies = match self
                .ctx
                .session
                .get(key.clone())
                // Every kept sample, not the latest per key (a query's default).
                .consolidation(zenoh::query::ConsolidationMode::None)
                .timeout(Duration::from_secs(2))
                .wait()
            {
                Ok(r) => r,
                Err(e) => {
                    tracing::warn!("zenoh: cannot ask {side} for {key}: {e}");
                    continue;
                }
            };
            while let Ok(reply) = replies.recv() {
                let Ok(sample) = reply.result() else { continue };
                let attachment = sample.attachment().map(|a| a.to_bytes().to_vec());
                self.on_binary(
                    index,
                    &sample.encoding().to_string(),
                    attachment.as_deref(),
                    &sample.payload().to_bytes(),
                );
            }
        }
        let handed = self.inbound.taken - before;
        if handed > 0 {
            tracing::info!("zenoh: took {handed} samples of the running episode from {side}");
        }
    }

    /// Another language's board: a named button input (only the buttons are taken as JSON).
    fn on_json(&mut self, index: usize, sample: &zenoh::sample::Sample) {
        let name = self.ctx.imports[index];
        match ButtonJson::parse(&sample.payload().to_bytes()) {
            Ok(b) => {
                self.json_seq += 1;
                let msg = b.message(self.json_seq, self.ctx.args.clock().now_ns());
                match self.send_button(index, &msg) {
                    Ok(()) => self.inbound.taken += 1,
                    Err(e) => tracing::warn!(service = name, "zenoh: not published: {e}"),
                }
            }
            Err(e) => {
                self.inbound.refused += 1;
                tracing::warn!(
                    key = sample.key_expr().as_str(),
                    "zenoh: refused a JSON input: {e} (e.g. {{\"kind\": \"press\", \"colour\": \"red\"}})"
                );
            }
        }
    }

    fn send_button(&mut self, index: usize, msg: &ButtonMsg) -> Result<(), String> {
        let bytes = codec::encode(msg).map_err(|e| e.to_string())?;
        self.ports[index].send(&bytes).map_err(|e| e.to_string())?;
        self.last_button_seq = msg.seq;
        Ok(())
    }

    /// A sample of an aware bridge: judged, moved into this side's clock, published.
    fn on_binary(&mut self, index: usize, encoding: &str, attachment: Option<&[u8]>, bytes: &[u8]) {
        let name = self.ctx.imports[index];
        let type_name = self.ports[index].spec().type_name;
        let verdict = self.inbound.judge(name, type_name, encoding, attachment);
        let side = match verdict {
            Verdict::Take { side, gap } => {
                if gap > 0 {
                    tracing::warn!(service = name, gap, "zenoh: samples from {side} never came");
                }
                side
            }
            Verdict::Duplicate => return,
            Verdict::Refuse(why) => {
                self.said += 1;
                if self.said <= 10 {
                    tracing::warn!("zenoh: refused: {why}");
                }
                return;
            }
        };
        if self.refused_sides.contains(&side) {
            self.inbound.refused += 1;
            return;
        }
        let known = self
            .ctx
            .shared
            .links
            .lock()
            .ok()
            .and_then(|l| l.offset(&side));
        let Some(offset) = known.or_else(|| self.clock_of(&side)) else {
            self.inbound.refused += 1;
            return;
        };
        match self.ports[index].send_shifted(bytes, offset) {
            Ok(stamp) => {
                if let Some(a) = attachment.and_then(|a| Attachment::decode(a).ok()) {
                    self.inbound.published(name, &a);
                }
                if Some(index) == self.buttons {
                    self.last_button_seq = stamp.seq.unwrap_or(self.last_button_seq);
                }
            }
            Err(e) => {
                self.inbound.refused += 1;
                tracing::warn!(service = name, "zenoh: not published: {e}");
            }
        }
    }

    /// `side`'s link did not come back in time: the session ends.
    fn gone(&mut self, side: &str, timeout: Duration) {
        let why = format!(
            "the link to {side} did not come back within {:.1} s",
            timeout.as_secs_f64()
        );
        let Some(i) = self.buttons else {
            if let Ok(mut f) = self.ctx.shared.failure.lock() {
                *f = Some(format!("{why}: this side's session ends"));
            }
            return;
        };
        // The person's board is gone: the session ends as when a person leaves.
        tracing::error!("zenoh: {why}: the person is taken to have left; the session ends");
        let leave = ButtonMsg::new(
            self.last_button_seq + 1,
            self.ctx.args.clock().now_ns(),
            ButtonInput::Leave,
        );
        if let Err(e) = self.send_button(i, &leave) {
            tracing::error!("zenoh: cannot end the session: {e}");
        }
    }

    /// Reads `side`'s clock and keeps it, or refuses the side (said once, with why).
    fn clock_of(&mut self, side: &str) -> Option<i64> {
        match read_clock(&self.ctx, side) {
            Ok(offset) => {
                if let Ok(mut l) = self.ctx.shared.links.lock() {
                    l.set_offset(side, offset);
                }
                self.refused_sides.retain(|s| s != side);
                Some(offset)
            }
            Err(e) => {
                if !self.refused_sides.iter().any(|s| s == side) {
                    tracing::warn!("zenoh: no sample of {side}'s is taken: {e}");
                    self.refused_sides.push(side.to_string());
                }
                None
            }
        }
    }
}

/// Reads `side`'s clock over the link: the offset of its experiment time from this one's, or
/// why the two cannot be one session.
fn read_clock(ctx: &ImportCtx, side: &str) -> Result<i64, String> {
    let key = wire::clock_key(&ctx.settings.site, side);
    let clock = ctx.args.clock();
    let mut readings = Vec::new();
    let mut facts = None;
    for _ in 0..5 {
        let asked_ns = clock.now_ns();
        let replies = ctx
            .session
            .get(key.clone())
            .timeout(Duration::from_secs(1))
            .wait()
            .map_err(|e| format!("cannot ask {side} for its clock: {e}"))?;
        let Ok(reply) = replies.recv() else { continue };
        let answered_ns = clock.now_ns();
        let Ok(sample) = reply.result() else { continue };
        let f: ClockFacts = serde_json::from_slice(&sample.payload().to_bytes())
            .map_err(|e| format!("{side} answered its clock with {e}"))?;
        readings.push(Reading {
            asked_ns,
            remote_ns: f.now_ns,
            answered_ns,
        });
        facts = Some(f);
    }
    let facts = facts.ok_or_else(|| {
        format!(
            "{side} did not answer for its experiment clock within 1 s (not an aware bridge? its JSON inputs are still taken)"
        )
    })?;
    if facts.speed != ctx.args.speed {
        return Err(format!(
            "{side} runs at speed {} and this side at {}: one session needs one speed",
            facts.speed, ctx.args.speed
        ));
    }
    if facts.experiment != ctx.experiment {
        return Err(format!(
            "{side} runs another experiment (its [experiment] differs from this side's): give both launch files the same [experiment]"
        ));
    }
    let (offset, round_trip) = link::offset(&readings).ok_or("no reading of its clock")?;
    tracing::info!(
        side,
        offset_ms = offset as f64 / 1e6,
        round_trip_us = round_trip as f64 / ctx.args.speed / 1e3,
        "zenoh: read the other side's experiment clock"
    );
    Ok(offset)
}
