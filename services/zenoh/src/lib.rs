//! The Zenoh bridge: a process of the graph that carries some of its iceoryx2 services to other
//! machines and brings others in, over Zenoh (the `zenoh` crate; the transport of ROS 2's
//! rmw_zenoh). A board machine's graph (board + bridge) and a robot machine's (task server,
//! arm, filter, arbiter, recorder + bridge) are then one session: the task server stays the
//! one sequencer, and neither graph knows that the other is remote.
//!
//! - **Export**: it subscribes to the local services of `export` and puts each sample on
//!   `aware/<site>/<service>` (see [`wire`]) as the one codec's bytes, with the message's
//!   versioned type name as the encoding's schema and an [`wire::Attachment`] (its side, its
//!   incarnation, a counter per service). Services in `json` are also put, in their named JSON
//!   form, on `aware/<site>/json/<service>`, for other languages.
//! - **Import**: it subscribes to the keys of `import` (remote samples only) and republishes
//!   each through an ordinary publisher of the local domain. A message of another version is
//!   refused by its type name; a duplicate is dropped; a gap in a sender's numbering is
//!   counted and said. Every point in experiment time is moved into this machine's clock
//!   (the other side's is read over the link when it comes up: [`link::offset`]). A service
//!   is never both exported and imported, so nothing comes back.
//! - **Links**: each bridge holds a liveliness token `aware/<site>/bridge/<side>` from its
//!   session's start; a bridge with `wait_for` is ready only once those sides are there. A
//!   lost link is said, Zenoh reconnects, and a link that does not come back within
//!   `link_timeout_ms` to a `required` side ends the session: on the side that imports the
//!   board's buttons, as if the person left (the task server ends it); elsewhere the bridge
//!   stops with an error. A restarted bridge takes the running episode from the other side
//!   again (what it missed; consumers drop what they had).
//!
//! [`ping`] is the floor of such a link: a ping and its echo over two sessions configured as
//! the bridges are (`aware bench latency --bridge`).

mod import;
pub mod link;
pub mod ping;
pub mod wire;

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use aware_interfaces::messages::ControlKind;
use aware_interfaces::services::{BOARD_BUTTONS, LAUNCH_CONTROL};
use aware_recorder::ports::{RecordPort, inspect, subscribe};
use aware_runtime::{
    Exit, Next, Ports, Process, ProcessDef, ProcessError, RuntimeError, ServiceArgs, ServiceFile,
    announce_ready, run_loop,
};
use zenoh::Wait;
use zenoh::bytes::Encoding;
use zenoh::qos::CongestionControl;
use zenoh::sample::{Locality, SampleKind};

use crate::import::{ImportCtx, Inbox};
use crate::link::{ClockFacts, Links};
use crate::wire::Attachment;

/// The bridge's settings (`config = { .. }` of its `[[process]]`).
#[derive(Debug, Clone, PartialEq, Eq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct Settings {
    /// The site: the first chunk of every key (`aware/<site>/...`); bridges of one session
    /// share it, other sessions on the same network use another.
    pub site: String,
    /// This bridge's name on the link (`board`, `robot`); unique in the site. Default: the
    /// graph's domain.
    pub side: String,
    /// Zenoh endpoints to connect to (`tcp/10.0.0.2:7447`); retried until they answer.
    pub connect: Vec<String>,
    /// Zenoh endpoints to listen on (`tcp/0.0.0.0:7447`; none by default).
    pub listen: Vec<String>,
    /// The local services to send (`aware/task/*`; `*` one segment, `**` the rest).
    pub export: Vec<String>,
    /// The remote services to publish here.
    pub import: Vec<String>,
    /// Of those, the services also mirrored as named JSON (export), or taken as named JSON
    /// (import: the board's buttons, `{"kind": "press", "colour": "red"}`).
    pub json: Vec<String>,
    /// The sides that must be linked before this bridge is ready (so its launcher begins the
    /// session only when they are there).
    pub wait_for: Vec<String>,
    /// The sides without which the session cannot go on: one whose link stays down for
    /// `link_timeout_ms` ends it. Default: those of `wait_for`.
    pub required: Vec<String>,
    /// How long a lost link to a required side may stay down before the session ends.
    pub link_timeout_ms: u64,
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            site: "lab".into(),
            side: String::new(),
            connect: Vec::new(),
            listen: Vec::new(),
            export: Vec::new(),
            import: Vec::new(),
            json: Vec::new(),
            wait_for: Vec::new(),
            required: Vec::new(),
            link_timeout_ms: 10_000,
        }
    }
}

impl Settings {
    /// The sides without which the session cannot go on: `required`, or else `wait_for`.
    pub fn required_sides(&self) -> &[String] {
        if self.required.is_empty() {
            &self.wait_for
        } else {
            &self.required
        }
    }
}

/// The process in the process table.
pub const PROCESS: ProcessDef = ProcessDef::new::<ZenohProcess>(
    "zenoh",
    "bridges services to other machines over Zenoh (export, import)",
);

#[derive(Debug)]
pub struct ZenohProcess;

/// The services a bridge with `s` carries: exported, imported.
fn carried(s: &Settings) -> Result<(Vec<&'static str>, Vec<&'static str>), String> {
    let exports = wire::expand("export", &s.export)?;
    let imports = wire::expand("import", &s.import)?;
    if let Some(both) = exports.iter().find(|e| imports.contains(e)) {
        return Err(format!(
            "{both} is both exported and imported: what came in would go out again"
        ));
    }
    Ok((exports, imports))
}

impl Process for ZenohProcess {
    type Settings = Settings;

    fn ports(config: &ServiceFile<Settings>) -> Ports {
        let (exports, imports) = carried(&config.process).unwrap_or_default();
        let mut subscribes = exports;
        if !subscribes.contains(&LAUNCH_CONTROL.name()) {
            subscribes.push(LAUNCH_CONTROL.name());
        }
        Ports {
            subscribes,
            publishes: imports,
            ..Ports::default()
        }
    }

    fn validate(config: &ServiceFile<Settings>) -> Result<(), String> {
        let s = &config.process;
        wire::check_chunk("site", &s.site)?;
        if !s.side.is_empty() {
            wire::check_chunk("side", &s.side)?;
        }
        for w in s.wait_for.iter().chain(&s.required) {
            wire::check_chunk("wait_for and required", w)?;
            if *w == s.side {
                return Err(format!(
                    "wait_for or required names this bridge's own side {w:?}"
                ));
            }
        }
        if s.connect.is_empty() && s.listen.is_empty() {
            return Err(
                "neither connect nor listen: give the other side's endpoint (connect = [\"tcp/10.0.0.2:7447\"]) or one to listen on".into(),
            );
        }
        for e in s.connect.iter().chain(&s.listen) {
            if !e.contains('/') {
                return Err(format!(
                    "endpoint {e:?}: a Zenoh endpoint is <protocol>/<address>, e.g. tcp/127.0.0.1:7447"
                ));
            }
        }
        let (exports, imports) = carried(s)?;
        if exports.is_empty() && imports.is_empty() {
            return Err("nothing to carry: give export or import".into());
        }
        for j in &s.json {
            let named = wire::expand("json", std::slice::from_ref(j))?;
            for n in named {
                if imports.contains(&n) && n != BOARD_BUTTONS.name() {
                    return Err(format!(
                        "json: {n} is imported, and only the board's buttons are taken as JSON"
                    ));
                }
                if !imports.contains(&n) && !exports.contains(&n) {
                    return Err(format!("json: {n} is neither exported nor imported"));
                }
            }
        }
        if s.link_timeout_ms == 0 {
            return Err("link_timeout_ms must be above 0".into());
        }
        Ok(())
    }

    fn run(args: &ServiceArgs, config: ServiceFile<Settings>) -> Result<Exit, ProcessError> {
        let experiment = format!("{:?}", config.experiment);
        run(args, &config.process, experiment)
    }
}

/// The Zenoh configuration of a bridge: a peer that connects and listens where it is told
/// and nowhere else (no multicast scouting: a lab's links are explicit, and two sessions on
/// one network must not find each other), retrying a connection every 0.1–1 s.
pub fn zenoh_config(s: &Settings) -> Result<zenoh::Config, String> {
    let json = serde_json::json!({
        "mode": "peer",
        "connect": {
            "endpoints": s.connect,
            "retry": { "period_init_ms": 100, "period_max_ms": 1000, "period_increase_factor": 2 },
        },
        "listen": { "endpoints": s.listen },
        "scouting": { "multicast": { "enabled": false } },
        // Open at once: the other side may come later (its link is watched, not awaited).
        "open": { "return_conditions": { "connect_scouted": false } },
    });
    zenoh::Config::from_json5(&json.to_string()).map_err(|e| format!("zenoh configuration: {e}"))
}

/// What the bridge shares between its threads.
pub(crate) struct Shared {
    pub links: Mutex<Links>,
    pub stop: AtomicBool,
    /// Why the session must end (a link that did not come back), for the main loop.
    pub failure: Mutex<Option<String>>,
}

fn sdk<E: std::fmt::Display>(what: &str) -> impl Fn(E) -> String + '_ {
    move |e| format!("zenoh: {what}: {e}")
}

/// Runs the bridge until a termination signal arrives or the session must end.
pub fn run(args: &ServiceArgs, s: &Settings, experiment: String) -> Result<Exit, ProcessError> {
    let (exports, imports) = carried(s)?;
    let side = if s.side.is_empty() {
        args.domain.clone()
    } else {
        s.side.clone()
    };
    let clock = args.clock();
    let rt = args.runtime()?;
    let export_ports: Vec<Box<dyn RecordPort>> = exports
        .iter()
        .map(|n| subscribe(&rt, n))
        .collect::<Result<_, _>>()?;
    let control = rt.subscriber(LAUNCH_CONTROL)?;
    let session = zenoh::open(zenoh_config(s)?)
        .wait()
        .map_err(sdk("cannot open a session"))?;
    tracing::info!(
        side,
        site = s.site,
        connect = ?s.connect,
        listen = ?s.listen,
        "zenoh: bridge up; exports {exports:?}, imports {imports:?}"
    );
    let incarnation = (u64::from(std::process::id()) << 32) ^ clock.now_ns();
    let shared = Arc::new(Shared {
        links: Mutex::new(Links::default()),
        stop: AtomicBool::new(false),
        failure: Mutex::new(None),
    });

    // The clock, for the other sides' importers.
    let facts = {
        let (speed, experiment) = (args.speed, experiment.clone());
        move || ClockFacts {
            now_ns: clock.now_ns(),
            speed,
            experiment: experiment.clone(),
        }
    };
    let _clock = session
        .declare_queryable(wire::clock_key(&s.site, &side))
        .callback(move |q| {
            let body = serde_json::to_vec(&facts()).unwrap_or_default();
            if let Err(e) = q.reply(q.key_expr().clone(), body).wait() {
                tracing::warn!("zenoh: cannot answer a clock query: {e}");
            }
        })
        .wait()
        .map_err(sdk("cannot declare the clock"))?;

    // Imports: one subscriber per key, into the import thread.
    let (tx, rx) = std::sync::mpsc::channel::<Inbox>();
    let mut subscribers = Vec::new();
    for (index, name) in imports.iter().enumerate() {
        let mut keys = vec![(wire::data_key(&s.site, name), false)];
        if s.json.iter().any(|p| wire::matches(p, name)) {
            keys.push((wire::json_key(&s.site, name), true));
        }
        for (key, json) in keys {
            let tx = tx.clone();
            let sub = session
                .declare_subscriber(key.clone())
                .allowed_origin(Locality::Remote)
                .callback(move |sample| {
                    let _ = tx.send(Inbox::Data {
                        index,
                        json,
                        sample,
                    });
                })
                .wait()
                .map_err(sdk(&format!("cannot subscribe to {key}")))?;
            subscribers.push(sub);
        }
    }
    let peers = {
        let (tx, site, me) = (tx.clone(), s.site.clone(), side.clone());
        session
            .liveliness()
            .declare_subscriber(wire::tokens_key(&s.site))
            .history(true)
            .callback(move |sample| {
                let key = sample.key_expr().as_str();
                if let Some(other) = wire::side_of_token(&site, key)
                    && other != me
                {
                    let _ = tx.send(Inbox::Peer {
                        side: other.to_string(),
                        up: sample.kind() == SampleKind::Put,
                    });
                }
            })
            .wait()
            .map_err(sdk("cannot watch the other sides"))?
    };
    drop(tx);
    let importer = {
        let ctx = ImportCtx {
            args: args.clone(),
            settings: s.clone(),
            imports: imports.clone(),
            session: session.clone(),
            shared: shared.clone(),
            experiment,
        };
        let (ready_tx, ready_rx) = std::sync::mpsc::channel();
        let handle = std::thread::Builder::new()
            .name("zenoh-import".into())
            .spawn(move || import::run(ctx, rx, ready_tx))
            .map_err(|e| format!("cannot start the import thread: {e}"))?;
        match ready_rx.recv() {
            Ok(Ok(())) => {}
            Ok(Err(e)) => return Err(e.into()),
            Err(_) => return Err("the import thread ended before its ports were up".into()),
        }
        handle
    };

    // Exports: one publisher per service, and its JSON mirror.
    let mut publishers = Vec::new();
    for (name, port) in exports.iter().zip(&export_ports) {
        let key = wire::data_key(&s.site, name);
        let data = session
            .declare_publisher(key.clone())
            .encoding(Encoding::from(wire::encoding_of(port.spec().type_name)))
            .congestion_control(CongestionControl::Block)
            .express(true)
            .wait()
            .map_err(sdk(&format!("cannot publish {key}")))?;
        let json = if s.json.iter().any(|p| wire::matches(p, name)) {
            let key = wire::json_key(&s.site, name);
            Some(
                session
                    .declare_publisher(key.clone())
                    .encoding(Encoding::APPLICATION_JSON.with_schema(port.spec().type_name))
                    .congestion_control(CongestionControl::Block)
                    .wait()
                    .map_err(sdk(&format!("cannot publish {key}")))?,
            )
        } else {
            None
        };
        publishers.push((data, json));
    }

    // What a reconnecting importer gets again: the recent past of the services with a
    // history (the running episode's task and events).
    let recent: Arc<Vec<Mutex<wire::Recent>>> = Arc::new(
        exports
            .iter()
            .map(|n| Mutex::new(wire::Recent::new(wire::kept(n))))
            .collect(),
    );
    let mut histories = Vec::new();
    for (i, name) in exports.iter().enumerate() {
        if wire::kept(name) == 0 {
            continue;
        }
        let key = wire::history_key(&s.site, &side, name);
        let recent = recent.clone();
        let encoding = wire::encoding_of(export_ports[i].spec().type_name);
        let q = session
            .declare_queryable(key.clone())
            .callback(move |q| {
                let kept: Vec<(Vec<u8>, Vec<u8>)> = match recent[i].lock() {
                    Ok(r) => r.samples().cloned().collect(),
                    Err(_) => return,
                };
                for (bytes, attachment) in kept {
                    let sent = q
                        .reply(q.key_expr().clone(), bytes)
                        .encoding(Encoding::from(encoding.clone()))
                        .attachment(attachment)
                        .wait();
                    if let Err(e) = sent {
                        tracing::warn!("zenoh: cannot hand over the past: {e}");
                        return;
                    }
                }
            })
            .wait()
            .map_err(sdk(&format!("cannot declare {key}")))?;
        histories.push(q);
    }

    // Ready only once the sides this one waits for are there.
    if !s.wait_for.is_empty() {
        let started = Instant::now();
        let mut said = Instant::now();
        tracing::info!(
            "zenoh: waiting for {:?} (connect {:?}, listen {:?})",
            s.wait_for,
            s.connect,
            s.listen
        );
        let exit = run_loop(&[control.listener()], || {
            control.drain(|_| {})?;
            if shared
                .links
                .lock()
                .map(|l| l.all_up(&s.wait_for))
                .unwrap_or(false)
            {
                return Ok(Next::Stop);
            }
            if said.elapsed() > Duration::from_secs(5) {
                said = Instant::now();
                tracing::info!(
                    "zenoh: still waiting for {:?} after {:.0} s",
                    s.wait_for,
                    started.elapsed().as_secs_f64()
                );
            }
            Ok(Next::Wait(Some(Duration::from_millis(20))))
        })?;
        if exit == Exit::Signal {
            shared.stop.store(true, Ordering::Relaxed);
            let _ = importer.join();
            return Ok(exit);
        }
        tracing::info!(
            "zenoh: linked to {:?} after {:.2} s",
            s.wait_for,
            started.elapsed().as_secs_f64()
        );
    }
    let _ready = announce_ready(&rt)?;

    // This side's token: there for the others from the session's start (a restarted bridge
    // joins a session under way: at once).
    let declare_token = || {
        session
            .liveliness()
            .declare_token(wire::token_key(&s.site, &side))
            .wait()
            .map_err(sdk("cannot declare this side's token"))
    };
    let mut token = if args.rejoining {
        Some(declare_token()?)
    } else {
        None
    };
    let mut counters = vec![0u64; exports.len()];
    let mut sent = 0u64;
    let mut export = |sent: &mut u64| -> Result<(), RuntimeError> {
        for (i, ((port, (data, json)), name)) in export_ports
            .iter()
            .zip(&publishers)
            .zip(&exports)
            .enumerate()
        {
            port.drain(&mut |_, bytes| {
                counters[i] += 1;
                let attachment = Attachment {
                    incarnation,
                    counter: counters[i],
                    side: side.clone(),
                }
                .encode();
                if let Ok(mut r) = recent[i].lock() {
                    r.keep(bytes, &attachment);
                }
                if let Err(e) = data.put(bytes.to_vec()).attachment(attachment).wait() {
                    tracing::warn!(service = *name, "zenoh: not sent: {e}");
                    return;
                }
                *sent += 1;
                if let Some(json) = json {
                    match inspect(name, bytes) {
                        Ok((_, value)) => {
                            if let Err(e) = json.put(value.to_string()).wait() {
                                tracing::warn!(service = *name, "zenoh: JSON not sent: {e}");
                            }
                        }
                        Err(e) => tracing::warn!(service = *name, "no named form: {e}"),
                    }
                }
            })?;
        }
        Ok(())
    };
    let mut listeners = vec![control.listener()];
    listeners.extend(export_ports.iter().map(|p| p.listener()));
    let mut failure = None;
    let exit = run_loop(&listeners, || {
        control.drain(|c| {
            if c.is(ControlKind::Start) && token.is_none() {
                match declare_token() {
                    Ok(t) => token = Some(t),
                    Err(e) => tracing::error!("{e}"),
                }
            }
        })?;
        export(&mut sent)?;
        if let Some(f) = shared.failure.lock().ok().and_then(|mut f| f.take()) {
            failure = Some(f);
            return Ok(Next::Stop);
        }
        Ok(Next::Wait(Some(Duration::from_millis(100))))
    })?;
    // What came since the last wake-up: the session's end, the last answers.
    export(&mut sent)?;
    shared.stop.store(true, Ordering::Relaxed);
    let inbound = importer.join().unwrap_or_default();
    drop((peers, subscribers, token, histories));
    tracing::info!(
        sent,
        received = inbound.taken,
        gaps = inbound.gaps,
        duplicates = inbound.duplicates,
        refused = inbound.refused,
        "zenoh: bridge done"
    );
    if let Some(f) = failure {
        return Err(f.into());
    }
    drop(session.close().wait());
    Ok(exit)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn file(s: Settings) -> ServiceFile<Settings> {
        ServiceFile {
            experiment: Default::default(),
            process: s,
        }
    }

    fn board_side() -> Settings {
        Settings {
            side: "board".into(),
            connect: vec!["tcp/127.0.0.1:7447".into()],
            export: vec!["aware/board/buttons".into()],
            import: vec!["aware/task/*".into(), "aware/launch/control".into()],
            ..Settings::default()
        }
    }

    #[test]
    fn its_ports_are_what_it_exports_and_imports() {
        let ports = ZenohProcess::ports(&file(board_side()));
        assert_eq!(
            ports.subscribes,
            ["aware/board/buttons", "aware/launch/control"]
        );
        assert_eq!(
            ports.publishes,
            [
                "aware/task/graph",
                "aware/task/events",
                "aware/task/screen",
                "aware/launch/control"
            ]
        );
        assert!(ZenohProcess::validate(&file(board_side())).is_ok());
    }

    #[test]
    fn a_configuration_that_would_loop_or_carry_nothing_is_refused() {
        let check = |s: Settings| ZenohProcess::validate(&file(s)).unwrap_err();
        let e = check(Settings {
            import: vec!["aware/board/*".into()],
            ..board_side()
        });
        assert!(e.contains("both exported and imported"), "{e}");
        let e = check(Settings {
            connect: vec![],
            ..board_side()
        });
        assert!(e.contains("neither connect nor listen"), "{e}");
        let e = check(Settings {
            connect: vec!["127.0.0.1:7447".into()],
            ..board_side()
        });
        assert!(e.contains("<protocol>/<address>"), "{e}");
        let e = check(Settings {
            json: vec!["aware/task/events".into()],
            ..board_side()
        });
        assert!(e.contains("only the board's buttons"), "{e}");
        let e = check(Settings {
            site: "a/b".into(),
            ..board_side()
        });
        assert!(e.contains("site"), "{e}");
        let e = check(Settings {
            export: vec![],
            import: vec![],
            ..board_side()
        });
        assert!(e.contains("nothing to carry"), "{e}");
        let e = check(Settings {
            wait_for: vec!["board".into()],
            ..board_side()
        });
        assert!(e.contains("own side"), "{e}");
    }

    #[test]
    fn the_zenoh_configuration_takes_the_endpoints() {
        assert!(zenoh_config(&board_side()).is_ok());
    }
}
