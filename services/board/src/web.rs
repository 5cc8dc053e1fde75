//! The web board: one page, embedded in the binary (no network beyond this machine, nothing
//! fetched), served on 127.0.0.1, and a WebSocket between it and the graph.
//!
//! Threads: the process's loop (the graph's side: [`super::run_view`]) turns each update into
//! one JSON message and sends it to every open page; a thread accepts connections, one thread
//! per connection serves the page or reads its socket; the input thread publishes what the
//! participant's page pressed. Every one of them sleeps in the kernel until something happens.
//!
//! One page is the participant's board; a second tab is a read-only view. A reload of the
//! participant's tab (it keeps its tab id in `sessionStorage`) takes its place back, and gets
//! what it needs to go on: the running episode, the screen, an episode's end. A gathering
//! button held when its page went away is released.

use std::io::{BufRead, BufReader, Write};
use std::net::{Shutdown, TcpListener, TcpStream};
use std::sync::mpsc;
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Duration;

use aware_core::experiment::ExperimentConfig;
use aware_core::rules::{GatherKind, Screen, ScreenContent};
use aware_core::task::{Actor, Colour, EdgeId, TaskGraph};
use aware_interfaces::messages::ButtonInput;
use aware_runtime::{Exit, ExperimentClock, RuntimeError, ServiceArgs, ServiceFile};
use serde_json::{Value, json};
use tungstenite::protocol::Role;
use tungstenite::{Message, WebSocket};

use super::view::Update;
use super::{Settings, run_view, spawn_input};

/// The page: HTML, CSS and script in one file.
pub const PAGE: &str = include_str!("../page/board.html");

/// The port when the launch file names none.
pub const DEFAULT_PORT: u16 = 8640;

/// How long a write to a page may block the graph's side before that page is dropped.
const WRITE_TIMEOUT: Duration = Duration::from_secs(2);

/// Runs the web board until the launcher stops it.
pub fn run(args: &ServiceArgs, config: &ServiceFile<Settings>) -> Result<Exit, RuntimeError> {
    let settings = &config.process;
    let rt = args.runtime()?;
    let listener = TcpListener::bind(("127.0.0.1", settings.port)).map_err(|e| {
        args.config_error(format!(
            "cannot listen on 127.0.0.1:{}: {e} (choose another `port` in the board's config, or 0 for any free one)",
            settings.port
        ))
    })?;
    let port = listener
        .local_addr()
        .map_err(|e| args.config_error(format!("no local address: {e}")))?
        .port();
    let (tx, rx) = mpsc::channel::<ButtonInput>();
    spawn_input(args, move |send| {
        for input in rx {
            if !send(input) {
                return;
            }
        }
    })?;
    let hub = Arc::new(Hub::new(tx, args.clock(), &config.experiment, port));
    let accepting = Arc::clone(&hub);
    std::thread::spawn(move || {
        for conn in listener.incoming() {
            let Ok(stream) = conn else { continue };
            let hub = Arc::clone(&accepting);
            std::thread::spawn(move || {
                if let Err(e) = serve(stream, &hub) {
                    tracing::debug!(error = %e, "a connection ended");
                }
            });
        }
    });
    let url = format!("http://127.0.0.1:{port}/");
    eprintln!("board: the participant's page is at {url}");
    if settings.open {
        open_browser(&url);
    }
    run_view(&rt, |_, u| hub.tell(&u), || {})
}

/// Opens `url` in this machine's browser, or says how to.
fn open_browser(url: &str) {
    match std::process::Command::new("xdg-open")
        .arg(url)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
    {
        Ok(_) => eprintln!("board: opening {url} in the browser"),
        Err(e) => {
            eprintln!("board: cannot open a browser here (xdg-open: {e}); open {url} yourself")
        }
    }
}

/// One open page.
struct Client {
    id: u64,
    ws: WebSocket<TcpStream>,
}

/// What a page that (re)connects is sent to catch up, besides `hello`.
#[derive(Default)]
struct Snapshot {
    /// The running episode's message, and when its preview ends (experiment ns).
    episode: Option<(Value, u64)>,
    screen: Option<Value>,
    end: Option<Value>,
}

#[derive(Default)]
struct HubState {
    next_id: u64,
    clients: Vec<Client>,
    /// The participant's connection and tab.
    participant: Option<(u64, String)>,
    /// The gathering button the participant holds.
    held: Option<GatherKind>,
    snapshot: Snapshot,
}

/// The pages and what the graph told them.
struct Hub {
    state: Mutex<HubState>,
    inputs: Mutex<mpsc::Sender<ButtonInput>>,
    clock: ExperimentClock,
    experiment: ExperimentConfig,
    port: u16,
}

impl Hub {
    fn new(
        inputs: mpsc::Sender<ButtonInput>,
        clock: ExperimentClock,
        experiment: &ExperimentConfig,
        port: u16,
    ) -> Hub {
        Hub {
            state: Mutex::new(HubState::default()),
            inputs: Mutex::new(inputs),
            clock,
            experiment: experiment.clone(),
            port,
        }
    }

    fn lock(&self) -> MutexGuard<'_, HubState> {
        // A page's thread that panicked leaves nothing half-done that matters here.
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }

    fn input(&self, input: ButtonInput) {
        let _ = self
            .inputs
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .send(input);
    }

    /// One update of the graph's side, to every page (and into the snapshot).
    fn tell(&self, u: &Update) {
        let msg = message(u, &self.experiment);
        let mut st = self.lock();
        match u {
            Update::EpisodeStart { .. } => {
                let until = self.clock.now_ns()
                    + self
                        .experiment
                        .session
                        .rules
                        .preview_ms
                        .saturating_mul(1_000_000);
                st.snapshot = Snapshot {
                    episode: Some((msg.clone(), until)),
                    ..Snapshot::default()
                };
            }
            Update::Screen { .. } => st.snapshot.screen = Some(msg.clone()),
            Update::EpisodeEnd { .. } | Update::Aborted { .. } => {
                st.snapshot.end = Some(msg.clone())
            }
            _ => {}
        }
        let text = msg.to_string();
        st.clients
            .retain_mut(|c| c.ws.send(Message::text(text.clone())).is_ok());
    }

    /// A page said hello from `tab`: it becomes the participant's board if there is none or it
    /// is the participant's tab again (a reload), else a view. It is sent its role and what
    /// it needs to catch up. Returns its id.
    fn join(&self, tab: String, mut ws: WebSocket<TcpStream>) -> u64 {
        let mut st = self.lock();
        let id = st.next_id;
        st.next_id += 1;
        let participant = match &st.participant {
            None => true,
            Some((old, t)) if *t == tab => {
                // The same tab again before its old socket closed: that one goes.
                let old = *old;
                st.clients.retain(|c| {
                    if c.id == old {
                        let _ = c.ws.get_ref().shutdown(Shutdown::Both);
                    }
                    c.id != old
                });
                if let Some(kind) = st.held.take() {
                    self.input(ButtonInput::Release(kind));
                }
                true
            }
            Some(_) => false,
        };
        if participant {
            st.participant = Some((id, tab));
        }
        let mut catch_up = vec![json!({
            "t": "hello",
            "role": if participant { "participant" } else { "viewer" },
            "port": self.port,
        })];
        if let Some((episode, until)) = &st.snapshot.episode {
            let mut episode = episode.clone();
            let left_ms = until.saturating_sub(self.clock.now_ns()) / 1_000_000;
            episode["preview_left_ms"] = json!(left_ms);
            catch_up.push(episode);
        }
        catch_up.extend(st.snapshot.screen.clone());
        catch_up.extend(st.snapshot.end.clone());
        let sent = catch_up
            .iter()
            .all(|m| ws.send(Message::text(m.to_string())).is_ok());
        if sent {
            st.clients.push(Client { id, ws });
        }
        id
    }

    /// A message from page `id`: the participant's presses, holds and releases are inputs;
    /// a view's are refused.
    fn on_message(&self, id: u64, text: &str) {
        let Some(input) = parse_input(text) else {
            // A page's `ping` is answered at once, without the graph: what the socket and the
            // browser alone take of a press's round trip.
            if let Some(pong) = pong(text) {
                let mut st = self.lock();
                if let Some(c) = st.clients.iter_mut().find(|c| c.id == id) {
                    let _ = c.ws.send(Message::text(pong.to_string()));
                }
            }
            return;
        };
        let mut st = self.lock();
        if st.participant.as_ref().map(|p| p.0) != Some(id) {
            let refusal = json!({"t": "refused", "why": "this tab only views the board"});
            if let Some(c) = st.clients.iter_mut().find(|c| c.id == id) {
                let _ = c.ws.send(Message::text(refusal.to_string()));
            }
            return;
        }
        match input {
            ButtonInput::Hold(k) => st.held = Some(k),
            ButtonInput::Release(k) if st.held == Some(k) => st.held = None,
            _ => {}
        }
        self.input(input);
    }

    /// Page `id` went away; the participant's releases what it held.
    fn leave(&self, id: u64) {
        let mut st = self.lock();
        st.clients.retain(|c| c.id != id);
        if st.participant.as_ref().map(|p| p.0) == Some(id) {
            st.participant = None;
            if let Some(kind) = st.held.take() {
                self.input(ButtonInput::Release(kind));
            }
        }
    }
}

/// A page's input: `{"t":"press","colour":"red"}`, `{"t":"hold","kind":"state"}`,
/// `{"t":"release","kind":"state"}`. A page cannot end the session (`leave`).
fn parse_input(text: &str) -> Option<ButtonInput> {
    let v: Value = serde_json::from_str(text).ok()?;
    let kind = || GatherKind::from_name(v["kind"].as_str()?);
    Some(match v["t"].as_str()? {
        "press" => ButtonInput::Press(Colour::from_name(v["colour"].as_str()?)?),
        "hold" => ButtonInput::Hold(kind()?),
        "release" => ButtonInput::Release(kind()?),
        _ => return None,
    })
}

/// The answer to a page's `{"t":"ping","n":N}`.
fn pong(text: &str) -> Option<Value> {
    let v: Value = serde_json::from_str(text).ok()?;
    (v["t"] == "ping").then(|| json!({"t": "pong", "n": v["n"]}))
}

fn colours(cs: &[Colour]) -> Vec<&'static str> {
    cs.iter().map(|c| c.name()).collect()
}

fn task_json(task: &TaskGraph) -> Value {
    let edges: Vec<Value> = task
        .edges()
        .iter()
        .map(|e| json!([e.from.0, e.to.0, e.actor.name(), e.colour.name()]))
        .collect();
    json!({
        "n_states": task.n_states(),
        "start": task.start().0,
        "goal": task.goal().0,
        "edges": edges,
        "human_board": colours(&task.human_board().buttons),
        "robot_board": colours(&task.robot_board().buttons),
    })
}

fn content_name(c: ScreenContent) -> &'static str {
    match c {
        ScreenContent::Blank => "blank",
        ScreenContent::Task => "task",
        ScreenContent::State => "state",
        ScreenContent::Robot => "robot",
    }
}

fn screen_json(s: &Screen, edge: Option<EdgeId>) -> Value {
    json!({
        "t": "screen",
        "content": content_name(s.content),
        "state": s.state.0,
        "turn": s.turn.map(Actor::name),
        "last": s.last_colour.map(Colour::name),
        "edge": edge.map(|e| e.0),
        "next": colours(&s.next_colours),
        "robot_target": s.robot_target.map(Colour::name),
    })
}

/// The message of one update for the page.
fn message(u: &Update, experiment: &ExperimentConfig) -> Value {
    let session = &experiment.session;
    match u {
        Update::EpisodeStart {
            participant,
            episode,
            task,
        } => {
            let rules = &session.rules;
            let delay = |k| rules.gather_delay_ns(k) / 1_000_000;
            json!({
                "t": "episode",
                "participant": participant,
                "episode": episode,
                "habituation": (*episode as usize) < session.habituation_episodes,
                "of": session.habituation_episodes + session.episodes,
                "preview_ms": rules.preview_ms,
                "preview_left_ms": rules.preview_ms,
                "hold_ms": {
                    "task": delay(GatherKind::Task),
                    "state": delay(GatherKind::State),
                    "robot": delay(GatherKind::Robot),
                },
                "task": task_json(task),
            })
        }
        Update::Screen { screen, edge } => screen_json(screen, *edge),
        Update::Pressed { colour } => json!({"t": "pressed", "colour": colour.name()}),
        Update::Sound => json!({"t": "sound"}),
        Update::Buzz => json!({"t": "buzz"}),
        Update::Shown(kind) => json!({"t": "shown", "kind": kind.name()}),
        Update::EpisodeEnd {
            episode,
            mistakes,
            duration_ns,
            score,
            ..
        } => json!({
            "t": "end",
            "episode": episode,
            "mistakes": mistakes,
            "time_s": *duration_ns as f64 * 1e-9,
            "score": score,
            "last": (*episode as usize + 1) >= session.habituation_episodes + session.episodes,
        }),
        Update::Aborted {
            episode,
            mistakes,
            duration_ns,
            ..
        } => json!({
            "t": "aborted",
            "episode": episode,
            "mistakes": mistakes,
            "time_s": *duration_ns as f64 * 1e-9,
        }),
    }
}

/// A request's head: its path and headers (names in lower case).
struct Head {
    path: String,
    headers: Vec<(String, String)>,
}

impl Head {
    fn header(&self, name: &str) -> Option<&str> {
        self.headers
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, v)| v.as_str())
    }
}

/// Reads a request head (at most 64 lines of 8 KiB); `None` at the end of the stream.
fn read_head(reader: &mut impl BufRead) -> std::io::Result<Option<Head>> {
    let mut lines = Vec::new();
    loop {
        let mut line = String::new();
        if reader.read_line(&mut line)? == 0 {
            return Ok(None);
        }
        let line = line.trim_end().to_string();
        if line.is_empty() {
            break;
        }
        if lines.len() >= 64 || line.len() > 8192 {
            return Err(std::io::Error::other("request head too large"));
        }
        lines.push(line);
    }
    let Some(request) = lines.first() else {
        return Ok(None);
    };
    let mut words = request.split_whitespace();
    let (Some("GET"), Some(path)) = (words.next(), words.next()) else {
        return Err(std::io::Error::other(format!("not a GET: {request}")));
    };
    let headers = lines[1..]
        .iter()
        .filter_map(|l| l.split_once(':'))
        .map(|(n, v)| (n.trim().to_ascii_lowercase(), v.trim().to_string()))
        .collect();
    Ok(Some(Head {
        path: path.to_string(),
        headers,
    }))
}

fn respond(stream: &mut TcpStream, status: &str, kind: &str, body: &[u8]) -> std::io::Result<()> {
    write!(
        stream,
        "HTTP/1.1 {status}\r\nContent-Type: {kind}\r\nContent-Length: {}\r\nCache-Control: no-store\r\nConnection: close\r\n\r\n",
        body.len()
    )?;
    stream.write_all(body)?;
    stream.flush()
}

/// Serves one connection: the page, or the WebSocket of a page.
fn serve(mut stream: TcpStream, hub: &Hub) -> std::io::Result<()> {
    stream.set_nodelay(true)?;
    let mut reader = BufReader::new(stream.try_clone()?);
    let Some(head) = read_head(&mut reader)? else {
        return Ok(());
    };
    match head.path.as_str() {
        "/" | "/index.html" => respond(
            &mut stream,
            "200 OK",
            "text/html; charset=utf-8",
            PAGE.as_bytes(),
        ),
        "/ws" => {
            // Only this board's own page may connect: a page of another site that the
            // browser has open must not press buttons.
            let own = [
                format!("http://127.0.0.1:{}", hub.port),
                format!("http://localhost:{}", hub.port),
            ];
            if head
                .header("origin")
                .is_some_and(|o| !own.iter().any(|x| x == o))
            {
                return respond(
                    &mut stream,
                    "403 Forbidden",
                    "text/plain",
                    b"not this board's page\n",
                );
            }
            let Some(key) = head.header("sec-websocket-key") else {
                return respond(
                    &mut stream,
                    "400 Bad Request",
                    "text/plain",
                    b"a WebSocket only\n",
                );
            };
            let accept = tungstenite::handshake::derive_accept_key(key.as_bytes());
            write!(
                stream,
                "HTTP/1.1 101 Switching Protocols\r\nUpgrade: websocket\r\nConnection: Upgrade\r\nSec-WebSocket-Accept: {accept}\r\n\r\n"
            )?;
            stream.flush()?;
            let early = reader.buffer().to_vec();
            drop(reader);
            page_socket(stream, early, hub)
        }
        _ => respond(&mut stream, "404 Not Found", "text/plain", b"not found\n"),
    }
}

/// A page's socket: its hello, then its inputs until it closes.
fn page_socket(stream: TcpStream, early: Vec<u8>, hub: &Hub) -> std::io::Result<()> {
    let writer = stream.try_clone()?;
    writer.set_write_timeout(Some(WRITE_TIMEOUT))?;
    let mut ws = WebSocket::from_partially_read(stream, early, Role::Server, None);
    let tab = loop {
        match ws.read() {
            Ok(Message::Text(t)) => {
                let v: Value = serde_json::from_str(t.as_str()).unwrap_or_default();
                if v["t"] == "hello" {
                    break v["tab"].as_str().unwrap_or("").to_string();
                }
            }
            Ok(Message::Close(_)) | Err(_) => return Ok(()),
            Ok(_) => {}
        }
    };
    let id = hub.join(tab, WebSocket::from_raw_socket(writer, Role::Server, None));
    loop {
        match ws.read() {
            Ok(Message::Text(t)) => hub.on_message(id, t.as_str()),
            Ok(Message::Close(_)) | Err(_) => break,
            Ok(_) => {}
        }
    }
    hub.leave(id);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_page_presses_holds_and_releases_but_cannot_leave() {
        assert_eq!(
            parse_input(r#"{"t":"press","colour":"light_blue"}"#),
            Some(ButtonInput::Press(Colour::LightBlue))
        );
        assert_eq!(
            parse_input(r#"{"t":"hold","kind":"state"}"#),
            Some(ButtonInput::Hold(GatherKind::State))
        );
        assert_eq!(
            parse_input(r#"{"t":"release","kind":"robot"}"#),
            Some(ButtonInput::Release(GatherKind::Robot))
        );
        assert_eq!(parse_input(r#"{"t":"leave"}"#), None);
        assert_eq!(parse_input(r#"{"t":"press","colour":"white"}"#), None);
        assert_eq!(parse_input("not json"), None);
        assert_eq!(
            pong(r#"{"t":"ping","n":7}"#),
            Some(json!({"t":"pong","n":7}))
        );
        assert_eq!(pong(r#"{"t":"press","colour":"red"}"#), None);
    }

    #[test]
    fn a_request_head_is_read_with_its_headers() {
        let text = "GET /ws HTTP/1.1\r\nHost: x\r\nSec-WebSocket-Key: abc\r\n\r\nrest";
        let mut r = std::io::Cursor::new(text.as_bytes());
        let head = read_head(&mut r).unwrap().unwrap();
        assert_eq!(head.path, "/ws");
        assert_eq!(head.header("sec-websocket-key"), Some("abc"));
        assert!(read_head(&mut std::io::Cursor::new(b"POST / HTTP/1.1\r\n\r\n")).is_err());
    }

    #[test]
    fn the_page_is_one_file_that_fetches_nothing() {
        assert!(PAGE.contains("<script>"));
        // The SVG namespace is a name, not an address that is fetched.
        let page = PAGE.replace("http://www.w3.org/2000/svg", "");
        for outside in ["http://", "https://", "src=", "@import", "url("] {
            assert!(!page.contains(outside), "the page must not load {outside}");
        }
    }

    #[test]
    fn an_episode_message_carries_the_task_both_boards_and_the_delays() {
        let experiment = ExperimentConfig::default();
        let task = TaskGraph::single_press();
        let m = message(
            &Update::EpisodeStart {
                participant: 1,
                episode: 0,
                task,
            },
            &experiment,
        );
        assert_eq!(m["t"], "episode");
        assert_eq!(m["task"]["edges"], json!([[0, 1, "human", "red"]]));
        assert_eq!(m["task"]["human_board"][0], "red");
        assert_eq!(m["hold_ms"]["state"], 1000);
        assert_eq!(m["habituation"], true);
    }
}
