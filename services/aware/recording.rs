//! `aware record`, `aware play`, `aware info`, `aware export` and `aware compare`: MCAP
//! recordings of a graph, made, played back and looked at. The file format and the recorder
//! and player processes are `aware_recorder`'s; this module is their command line.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use anyhow::{Context, Result, bail};
use aware_interfaces::log::{HeaderLine, LOG_FORMAT, LOG_VERSION, write_log};
use aware_interfaces::services;
use aware_recorder::file::{self, About, Recording};
use aware_recorder::play::PlayerConfig;
use aware_recorder::record::RecorderConfig;
use aware_runtime::{Exit, Runtime};

/// A default recording name: `recordings/aware-<UTC time>.mcap`.
pub fn default_name() -> PathBuf {
    let stamp = humantime::format_rfc3339_seconds(std::time::SystemTime::now())
        .to_string()
        .replace(':', "-");
    PathBuf::from("recordings").join(format!("aware-{stamp}.mcap"))
}

/// Reads a recording and says on stderr how much of a damaged one was recovered.
pub fn open(path: &Path) -> Result<Recording> {
    let r = file::read(path)?;
    if let Some(report) = r.damage_report() {
        eprintln!("warning: {report}");
    }
    Ok(r)
}

/// Whether `path` is an MCAP file (by its first bytes).
pub fn is_mcap(path: &Path) -> bool {
    let mut magic = [0u8; 8];
    File::open(path)
        .and_then(|mut f| std::io::Read::read_exact(&mut f, &mut magic))
        .is_ok_and(|()| magic == mcap::MAGIC)
}

// ---------------------------------------------------------------------------------------------
// aware record

#[derive(Debug, clap::Args)]
pub struct RecordArgs {
    /// The iceoryx2 domain of the running graph (`aware launch` prints it)
    #[arg(long)]
    domain: String,
    /// The MCAP file to write (default: recordings/aware-<time>.mcap)
    #[arg(short, long)]
    output: Option<PathBuf>,
    /// Record only these topics (exact names, or prefixes ending in '*'); repeatable
    #[arg(long, value_name = "PATTERN")]
    include: Vec<String>,
    /// Do not record these topics; repeatable
    #[arg(long, value_name = "PATTERN")]
    exclude: Vec<String>,
    /// Close a chunk at least this often (what a crash of the recorder can lose)
    #[arg(long, default_value_t = 500)]
    flush_ms: u64,
}

pub fn record(args: RecordArgs) -> Result<ExitCode> {
    let output = args.output.unwrap_or_else(default_name);
    if let Some(dir) = output.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    }
    let mut config = RecorderConfig {
        output: output.to_string_lossy().into_owned(),
        include: args.include,
        flush_ms: args.flush_ms,
        created_by: std::env::args().collect::<Vec<_>>().join(" "),
        ..Default::default()
    };
    if !args.exclude.is_empty() {
        config.exclude = args.exclude;
    }
    aware_runtime::domain_config(&args.domain)?;
    // A graph that runs already: its clock and experiment, from what its launcher left.
    let running = aware_runtime::live_nodes(&args.domain) > 0;
    let facts = aware_runtime::graph_facts(&args.domain);
    let (speed, origin_ns) = match &facts {
        Some(f) => (f.speed, f.origin_ns),
        None => {
            if running {
                eprintln!(
                    "note: no launcher of `aware launch` runs domain {}: its speed is taken as 1",
                    args.domain
                );
            }
            (1.0, aware_runtime::monotonic_ns())
        }
    };
    let rt = Runtime::new(&format!("recorder{}", std::process::id()), &args.domain)?;
    eprintln!(
        "recording domain {} to {} ({}; Ctrl-C to finish the file)",
        args.domain,
        output.display(),
        if running {
            "joined the running graph; ends with it"
        } else {
            "no graph runs there yet; ends when the one that comes has gone"
        }
    );
    let recorded = aware_recorder::record::record(
        &rt,
        &config,
        About {
            created_by: config.created_by.clone(),
            domain: args.domain.clone(),
            speed,
            origin_ns,
            experiment_json: facts
                .as_ref()
                .and_then(|f| f.experiment.as_ref())
                .map(|e| e.to_string()),
            joined_late: running,
            ..Default::default()
        },
        &aware_runtime::ExperimentClock::new(origin_ns, speed),
        aware_recorder::record::Joining::Attached(&args.domain),
    );
    drop(rt);
    aware_runtime::leave_domain(&args.domain);
    let recorded = recorded?;
    let before = recorded.before_first();
    eprintln!(
        "wrote {}: {} messages, {} missing{}",
        recorded.path.display(),
        recorded.messages(),
        recorded.missing(),
        if before > 0 {
            format!(
                "; joined mid-session: {before} were published before it (`aware info` shows where)"
            )
        } else {
            String::new()
        }
    );
    Ok(ExitCode::SUCCESS)
}

// ---------------------------------------------------------------------------------------------
// aware play

#[derive(Debug, clap::Args)]
pub struct PlayArgs {
    /// The recording (MCAP)
    file: PathBuf,
    /// The iceoryx2 domain to publish into
    #[arg(long)]
    domain: String,
    /// Recorded time runs this many times faster
    #[arg(long, default_value_t = 1.0)]
    rate: f64,
    /// As fast as the subscribers take the messages (none is dropped)
    #[arg(long)]
    max: bool,
    /// Skip this many seconds after the session's start
    #[arg(long, default_value_t = 0.0, value_name = "SECONDS")]
    start_offset: f64,
    /// Start again at the end
    #[arg(long = "loop")]
    repeat: bool,
    /// Play only these topics (exact names, or prefixes ending in '*'); repeatable
    #[arg(long, value_name = "PATTERN")]
    topics: Vec<String>,
    /// Do not play these topics; repeatable
    #[arg(long, value_name = "PATTERN")]
    exclude: Vec<String>,
}

/// Space or 'p' on a terminal pauses and resumes; the terminal is restored on drop.
struct KeyPause {
    saved: Option<String>,
}

impl KeyPause {
    fn start(paused: Arc<AtomicBool>) -> KeyPause {
        use std::io::IsTerminal;
        if !std::io::stdin().is_terminal() {
            return KeyPause { saved: None };
        }
        let stty = |args: &[&str]| {
            std::process::Command::new("stty")
                .args(args)
                .stdin(std::process::Stdio::inherit())
                .output()
                .ok()
                .filter(|o| o.status.success())
                .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
        };
        let saved = stty(&["-g"]);
        if saved.is_none() || stty(&["-icanon", "-echo", "min", "1"]).is_none() {
            return KeyPause { saved: None };
        }
        eprintln!("space: pause / resume");
        std::thread::spawn(move || {
            use std::io::Read;
            let mut byte = [0u8; 1];
            while std::io::stdin().read_exact(&mut byte).is_ok() {
                if byte[0] == b' ' || byte[0] == b'p' {
                    let now = !paused.fetch_xor(true, Ordering::SeqCst);
                    eprintln!("{}", if now { "paused" } else { "resumed" });
                }
            }
        });
        KeyPause { saved }
    }
}

impl Drop for KeyPause {
    fn drop(&mut self) {
        if let Some(s) = &self.saved {
            let _ = std::process::Command::new("stty")
                .arg(s)
                .stdin(std::process::Stdio::inherit())
                .status();
        }
    }
}

pub fn play(args: PlayArgs) -> Result<ExitCode> {
    let recording = open(&args.file)?;
    let config = PlayerConfig {
        file: args.file.to_string_lossy().into_owned(),
        topics: args.topics,
        exclude: args.exclude,
        rate: args.rate,
        max: args.max,
        start_offset_s: args.start_offset,
        repeat: args.repeat,
        wait_start: false,
        exit_at_end: true,
        // The last samples must be taken before the publishers go (see PlayerConfig).
        linger_ms: 1000,
        follow_events: false,
    };
    let topics = aware_recorder::play::check(&recording, &config)?;
    aware_runtime::domain_config(&args.domain)?;
    let rt = Runtime::new(&format!("player{}", std::process::id()), &args.domain)?;
    eprintln!(
        "playing {} ({} topics) into domain {}",
        args.file.display(),
        topics.len(),
        args.domain
    );
    let paused = Arc::new(AtomicBool::new(false));
    let _keys = KeyPause::start(paused.clone());
    let played = aware_recorder::play::play(&rt, &recording, &config, None, &paused);
    drop(rt);
    aware_runtime::leave_domain(&args.domain);
    let played = played?;
    eprintln!("played {} messages", played.messages);
    Ok(if played.exit == Exit::Signal {
        ExitCode::from(130)
    } else {
        ExitCode::SUCCESS
    })
}

// ---------------------------------------------------------------------------------------------
// aware info

#[derive(Debug, clap::Args)]
pub struct InfoArgs {
    /// The recording (MCAP)
    file: PathBuf,
    /// Print JSON instead of a table
    #[arg(long)]
    json: bool,
}

pub fn info(args: InfoArgs) -> Result<ExitCode> {
    let r = file::read(&args.file)?;
    let info = aware_recorder::report::info(&r);
    if args.json {
        println!("{}", serde_json::to_string_pretty(&info)?);
        return Ok(ExitCode::SUCCESS);
    }
    println!("{}", info.file);
    println!(
        "  size        {} bytes in {} chunks, {}",
        info.size_bytes,
        info.chunks,
        if info.complete {
            "complete"
        } else {
            "NOT finished (no footer)"
        }
    );
    for d in &info.damage {
        println!("  damage      {d}");
    }
    if !info.damage.is_empty() {
        println!(
            "  recovered   {} messages ({} of {} bytes readable)",
            info.recovered_messages, r.readable_bytes, info.size_bytes
        );
    }
    println!("  written by  {}", info.library);
    for key in ["created_by", "domain", "speed"] {
        if let Some(v) = info.how_made.get(key) {
            println!("  {key:<11} {v}");
        }
    }
    if let Some(e) = aware_recorder::episodes::experiment_of(&r) {
        println!(
            "  experiment  seed {}, {} participants, {} + {} episodes each",
            e.seed, e.participants, e.session.habituation_episodes, e.session.episodes
        );
    }
    println!(
        "  duration    {:.2} s; {} episodes of {} participants{}",
        info.duration_s,
        info.episodes,
        info.participants,
        match (info.unfinished_episodes, info.aborted_episodes) {
            (0, 0) => String::new(),
            (u, 0) => format!(" ({u} unfinished)"),
            (0, a) => format!(" ({a} aborted)"),
            (u, a) => format!(" ({u} unfinished, {a} aborted)"),
        }
    );
    let missing: u64 = info.topics.iter().map(|t| t.missing).sum();
    println!(
        "  drops       {missing} sequence numbers missing; {} gaps noted while recording",
        info.gaps_seen_while_recording
    );
    let before: u64 = info.topics.iter().map(|t| t.before_first).sum();
    if info.joined_late {
        println!(
            "  joined      mid-session: {before} messages were published before their topic's first recorded one (column 'before')"
        );
    }
    let before_col = |v: String| {
        if info.joined_late {
            format!(" {v:>8}")
        } else {
            String::new()
        }
    };
    println!(
        "\n  {:<26} {:<28} {:>9} {:>11} {:>8}{}",
        "topic",
        "type",
        "messages",
        "bytes",
        "missing",
        before_col("before".into())
    );
    for t in &info.topics {
        println!(
            "  {:<26} {:<28} {:>9} {:>11} {:>8}{}{}",
            t.topic,
            t.schema,
            t.messages,
            t.bytes,
            t.missing,
            before_col(t.before_first.to_string()),
            if t.undecodable > 0 {
                format!("  ({} do not decode)", t.undecodable)
            } else {
                String::new()
            }
        );
    }
    if !info.attachments.is_empty() {
        println!("\n  attachments");
        for a in &info.attachments {
            println!("    {a}");
        }
    }
    Ok(ExitCode::SUCCESS)
}

// ---------------------------------------------------------------------------------------------
// aware export

#[derive(Debug, clap::Args)]
#[command(group(clap::ArgGroup::new("to").required(true).multiple(true)))]
pub struct ExportArgs {
    /// The recording (MCAP)
    file: PathBuf,
    /// Write the session as a JSON Lines log (the interchange format `aware eval` reads)
    #[arg(long, value_name = "OUT", group = "to")]
    jsonl: Option<PathBuf>,
    /// Write the same channels JSON-encoded with JSON Schemas (for Foxglove and other viewers)
    #[arg(long, value_name = "OUT", group = "to")]
    mcap_json: Option<PathBuf>,
}

pub fn export(args: ExportArgs) -> Result<ExitCode> {
    let r = open(&args.file)?;
    if let Some(out) = &args.jsonl {
        let session = aware_recorder::episodes::session(&r);
        for p in &session.problems {
            eprintln!("{}: {p}", args.file.display());
        }
        let header = HeaderLine {
            format: LOG_FORMAT.into(),
            version: LOG_VERSION,
            created_by: format!(
                "aware {} export {}",
                env!("CARGO_PKG_VERSION"),
                args.file.display()
            ),
            seed: session.experiment.as_ref().map(|e| e.seed),
            config: session
                .experiment
                .as_ref()
                .and_then(|e| serde_json::to_value(e).ok()),
        };
        let f = File::create(out).with_context(|| format!("cannot create {}", out.display()))?;
        let mut w = BufWriter::new(f);
        write_log(&mut w, &header, &[], &session.episodes)
            .and_then(|()| w.flush())
            .with_context(|| format!("cannot write {}", out.display()))?;
        eprintln!(
            "wrote {}: {} episodes",
            out.display(),
            session.episodes.len()
        );
    }
    if let Some(out) = &args.mcap_json {
        let bar = crate::progress::bar("export", r.messages.len() as u64);
        let done = aware_recorder::report::export_json(&r, out, &mut |n| {
            bar.set_position(n as u64);
        });
        bar.finish_and_clear();
        let done = done?;
        if done.undecodable > 0 {
            eprintln!(
                "warning: {} messages do not decode and were left out",
                done.undecodable
            );
        }
        eprintln!(
            "wrote {}: {} messages, JSON-encoded",
            out.display(),
            done.messages
        );
    }
    Ok(ExitCode::SUCCESS)
}

// ---------------------------------------------------------------------------------------------
// aware compare

#[derive(Debug, clap::Args)]
pub struct CompareArgs {
    /// The first recording
    a: PathBuf,
    /// The second recording
    b: PathBuf,
    /// Topics to compare (default: the filter's and the arbiter's outputs)
    #[arg(long, value_delimiter = ',')]
    topics: Vec<String>,
}

pub fn compare(args: CompareArgs) -> Result<ExitCode> {
    let a = open(&args.a)?;
    let b = open(&args.b)?;
    let topics = if args.topics.is_empty() {
        vec![
            services::BELIEF_PREDICTION.to_string(),
            services::BELIEF_ESTIMATE.to_string(),
            services::SA_ASSESSMENT.to_string(),
        ]
    } else {
        args.topics
    };
    for t in &topics {
        if a.channel_of(t).is_none() && b.channel_of(t).is_none() {
            bail!("neither recording has the topic {t}");
        }
    }
    let differences = aware_recorder::report::compare(&a, &b, &topics);
    for t in &topics {
        let n = a.messages_of(t).count();
        let same = !differences.iter().any(|d| d.starts_with(&format!("{t}:")));
        println!(
            "{t:<26} {:>7} messages  {}",
            n,
            if same { "identical" } else { "DIFFERENT" }
        );
    }
    for d in &differences {
        println!("  {d}");
    }
    Ok(if differences.is_empty() {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}
