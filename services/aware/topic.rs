//! `aware topic`: look at a running graph's services from outside, as `ros2 topic` does —
//! which exist with how many publishers and subscribers, each message as JSON as it comes, and
//! how often they come. The tool joins the graph's domain as one more node and leaves it.

use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use aware_interfaces::services;
use aware_recorder::ports::{
    inspect, inspect_wire, named_schema, port_counts, port_nodes, subscribe,
};
use aware_runtime::{Exit, Next, Runtime, run_loop};

#[derive(Debug, clap::Subcommand)]
pub enum TopicCommand {
    /// The graph's services in a running domain: message type, publishers, subscribers
    List {
        /// The iceoryx2 domain (`aware domains` lists them)
        #[arg(long)]
        domain: String,
        /// Print one JSON object instead of the table
        #[arg(long)]
        json: bool,
    },
    /// Print each message of a topic as one JSON line as it arrives, with words for codes
    /// (Ctrl-C ends)
    Echo {
        /// The topic (`aware topic list` names them)
        topic: String,
        /// The iceoryx2 domain
        #[arg(long)]
        domain: String,
        /// Stop after this many messages
        #[arg(short = 'n', long)]
        count: Option<u64>,
        /// The form the message travels in: codes as numbers (`"colour": 4`)
        #[arg(long)]
        wire: bool,
    },
    /// One topic: its message type and version, who publishes and who subscribes to it now
    /// (node and pid), how much history a late joiner gets, and the fields of its named form
    Info {
        /// The topic
        topic: String,
        /// The iceoryx2 domain
        #[arg(long)]
        domain: String,
        /// Print one JSON object instead of the text
        #[arg(long)]
        json: bool,
    },
    /// How many messages of a topic arrive per second, over a window
    Hz {
        /// The topic
        topic: String,
        /// The iceoryx2 domain
        #[arg(long)]
        domain: String,
        /// The window (seconds of wall time)
        #[arg(long, default_value_t = 5.0)]
        seconds: f64,
    },
}

pub fn run(cmd: TopicCommand) -> Result<ExitCode> {
    match cmd {
        TopicCommand::List { domain, json } => list(&domain, json),
        TopicCommand::Echo {
            topic,
            domain,
            count,
            wire,
        } => echo(&topic, &domain, count, wire),
        TopicCommand::Info {
            topic,
            domain,
            json,
        } => info(&topic, &domain, json),
        TopicCommand::Hz {
            topic,
            domain,
            seconds,
        } => hz(&topic, &domain, seconds),
    }
}

/// Joins `domain` if a graph runs in it, runs `f`, and leaves the domain as it found it.
fn in_domain<R>(domain: &str, f: impl FnOnce(&Runtime) -> Result<R>) -> Result<R> {
    aware_runtime::domain_config(domain)?;
    if aware_runtime::live_nodes(domain) == 0 {
        bail!("domain {domain}: nothing runs there (`aware domains` lists the domains)");
    }
    let rt = Runtime::new(&format!("topic-{}", std::process::id()), domain)?;
    let out = f(&rt);
    aware_runtime::quiet_departure();
    drop(rt);
    aware_runtime::leave_domain(domain);
    out
}

/// A topic of this build, or an error naming the ones there are.
fn known(topic: &str) -> Result<()> {
    if services::find(topic).is_none() {
        let names: Vec<&str> = services::ALL.iter().map(|s| s.name).collect();
        bail!("no topic {topic:?} (one of {})", names.join(", "));
    }
    Ok(())
}

fn info(topic: &str, domain: &str, json: bool) -> Result<ExitCode> {
    known(topic)?;
    let spec = services::find(topic).ok_or_else(|| anyhow::anyhow!("no topic {topic:?}"))?;
    let Some((publishers, subscribers)) = in_domain(domain, |rt| Ok(port_nodes(rt, topic)?))?
    else {
        bail!("domain {domain}: no service {topic} (yet)");
    };
    let history = aware_runtime::history_of(topic);
    // The fields of its named form, from its schema.
    let schema: serde_json::Value = named_schema(topic)
        .and_then(|s| serde_json::from_slice(&s).ok())
        .unwrap_or_default();
    let mut fields: Vec<String> = schema["properties"]
        .as_object()
        .map(|p| p.keys().cloned().collect())
        .unwrap_or_default();
    for variant in schema["oneOf"].as_array().into_iter().flatten() {
        for key in variant["properties"]
            .as_object()
            .into_iter()
            .flatten()
            .map(|(k, _)| k)
        {
            if !fields.contains(key) {
                fields.push(key.clone());
            }
        }
    }
    let nodes = |ports: &[(String, u32)]| -> Vec<serde_json::Value> {
        ports
            .iter()
            .map(|(name, pid)| serde_json::json!({ "node": name, "pid": pid }))
            .collect()
    };
    if json {
        println!(
            "{:#}",
            serde_json::json!({
                "topic": topic,
                "type": spec.type_name,
                "publisher": spec.publisher,
                "publishers": nodes(&publishers),
                "subscribers": nodes(&subscribers),
                "history": history,
                "fields": fields,
            })
        );
        return Ok(ExitCode::SUCCESS);
    }
    let show = |ports: &[(String, u32)]| {
        if ports.is_empty() {
            "none".to_string()
        } else {
            ports
                .iter()
                .map(|(n, pid)| format!("{n} (pid {pid})"))
                .collect::<Vec<_>>()
                .join(", ")
        }
    };
    println!("{topic}");
    println!(
        "  type         {} (published by the {})",
        spec.type_name, spec.publisher
    );
    println!("  publishers   {}", show(&publishers));
    println!("  subscribers  {}", show(&subscribers));
    println!(
        "  history      {}",
        if history == 0 {
            "none: a late joiner gets what comes next".to_string()
        } else {
            format!("the last {history} messages, for a late joiner")
        }
    );
    println!("  named form   {}", fields.join(", "));
    Ok(ExitCode::SUCCESS)
}

/// `aware iox2-config`: the iceoryx2 configuration of an aware domain, for iceoryx2's own
/// tools (`iox2 service list` run where it finds `config/iceoryx2.toml`).
#[derive(Debug, clap::Args)]
pub struct Iox2ConfigArgs {
    /// The domain (`aware domains` lists them)
    domain: String,
    /// Where to write it (iox2 reads config/iceoryx2.toml from the folder it runs in)
    #[arg(short, long, default_value = "config/iceoryx2.toml")]
    output: std::path::PathBuf,
}

pub fn iox2_config(args: Iox2ConfigArgs) -> Result<ExitCode> {
    let config = aware_runtime::domain_config(&args.domain)?;
    let text = toml::to_string(&config).context("cannot write the configuration as TOML")?;
    if let Some(dir) = args.output.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    }
    std::fs::write(&args.output, text)
        .with_context(|| format!("cannot write {}", args.output.display()))?;
    eprintln!(
        "wrote {}: iceoryx2's configuration of domain {} (iox2 run from {} sees its services)",
        args.output.display(),
        args.domain,
        args.output
            .parent()
            .and_then(|p| p.parent())
            .filter(|p| !p.as_os_str().is_empty())
            .map_or(".".to_string(), |p| p.display().to_string())
    );
    Ok(ExitCode::SUCCESS)
}

fn list(domain: &str, json: bool) -> Result<ExitCode> {
    let rows = in_domain(domain, |rt| {
        let mut rows = Vec::new();
        for spec in services::ALL.iter() {
            if let Some((publishers, subscribers)) = port_counts(rt, spec.name)? {
                rows.push((spec, publishers, subscribers));
            }
        }
        Ok(rows)
    })?;
    if json {
        let topics: Vec<serde_json::Value> = rows
            .iter()
            .map(|(spec, p, s)| {
                serde_json::json!({
                    "topic": spec.name,
                    "type": spec.type_name,
                    "publisher": spec.publisher,
                    "publishers": p,
                    "subscribers": s,
                    // This tool's own subscriber is not among them: it only looked.
                })
            })
            .collect();
        println!(
            "{:#}",
            serde_json::json!({ "domain": domain, "topics": topics })
        );
        return Ok(ExitCode::SUCCESS);
    }
    println!(
        "{:<26} {:<26} {:>4} {:>4}  published by",
        "topic", "type", "pub", "sub"
    );
    for (spec, p, s) in rows {
        println!(
            "{:<26} {:<26} {:>4} {:>4}  {}",
            spec.name, spec.type_name, p, s, spec.publisher
        );
    }
    Ok(ExitCode::SUCCESS)
}

fn echo(topic: &str, domain: &str, count: Option<u64>, wire: bool) -> Result<ExitCode> {
    known(topic)?;
    let exit = in_domain(domain, |rt| {
        let port = subscribe(rt, topic)?;
        let mut seen = 0u64;
        let mut bad = 0u64;
        let exit = run_loop(&[port.listener()], || {
            port.drain(&mut |_, bytes| {
                if count.is_some_and(|n| seen >= n) {
                    return;
                }
                let decoded = if wire {
                    inspect_wire(topic, bytes)
                } else {
                    inspect(topic, bytes)
                };
                match decoded {
                    Ok((_, json)) => println!("{json}"),
                    Err(e) => {
                        bad += 1;
                        eprintln!("{topic}: a message does not decode: {e}");
                    }
                }
                seen += 1;
            })?;
            Ok(if count.is_some_and(|n| seen >= n) {
                Next::Stop
            } else {
                Next::Wait(None)
            })
        })?;
        if bad > 0 {
            eprintln!("{bad} of {seen} messages did not decode");
        }
        Ok(exit)
    })?;
    Ok(if exit == Exit::Signal {
        ExitCode::from(130)
    } else {
        ExitCode::SUCCESS
    })
}

fn hz(topic: &str, domain: &str, seconds: f64) -> Result<ExitCode> {
    known(topic)?;
    if !(seconds.is_finite() && seconds > 0.0) {
        bail!("--seconds {seconds}: a window is > 0 s");
    }
    let window = Duration::from_secs_f64(seconds);
    let (n, took, exit) = in_domain(domain, |rt| {
        let port = subscribe(rt, topic)?;
        // The first batch is the service's history (tasks and events keep one for
        // late joiners), not a rate: counting starts after it.
        let mut start: Option<Instant> = None;
        let mut n = 0u64;
        let mut last_line = Instant::now();
        let begun = Instant::now();
        let exit = run_loop(&[port.listener()], || {
            let got = port.drain(&mut |_, _| {})?;
            match start {
                None if got > 0 => start = Some(Instant::now()),
                None => {}
                Some(_) => n += got as u64,
            }
            if let Some(t0) = start {
                if last_line.elapsed() >= Duration::from_secs(1) {
                    last_line = Instant::now();
                    let s = t0.elapsed().as_secs_f64();
                    eprintln!("{topic}: {:.1} msg/s over {s:.1} s", n as f64 / s);
                }
                if t0.elapsed() >= window {
                    return Ok(Next::Stop);
                }
                return Ok(Next::Wait(Some(window.saturating_sub(t0.elapsed()))));
            }
            // Nothing yet: say so now and then, and give up after the window.
            if begun.elapsed() >= window * 2 {
                return Ok(Next::Stop);
            }
            Ok(Next::Wait(Some(Duration::from_secs(1))))
        })?;
        Ok((n, start.map(|t| t.elapsed()), exit))
    })?;
    match took {
        Some(t) => println!(
            "{topic}: {:.1} msg/s ({n} messages in {:.1} s)",
            n as f64 / t.as_secs_f64(),
            t.as_secs_f64()
        ),
        None => println!("{topic}: no message in {:.1} s", (window * 2).as_secs_f64()),
    }
    Ok(if exit == Exit::Signal {
        ExitCode::from(130)
    } else {
        ExitCode::SUCCESS
    })
}
