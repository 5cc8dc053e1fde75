//! A plan in words (`aware launch --dry-run`, and the recording's `launch/resolved.txt`) and as
//! a Graphviz DOT drawing (`aware graph`).

use std::fmt::Write;

use aware_interfaces::services;

use crate::plan::{Plan, ProcessPlan, Restart, Scheduling};

/// What the launcher itself subscribes to, for the supervision and the session's watch.
pub fn launcher_subscribes() -> Vec<&'static str> {
    [crate::supervise::SUBSCRIBES, crate::watch::SUBSCRIBES].concat()
}

fn list(v: &[String]) -> String {
    if v.is_empty() {
        "-".into()
    } else {
        v.join(", ")
    }
}

/// The resolved graph: the experiment, each process in start order with its ports, restart
/// policy and placement, and each service with its type, publishers and subscribers.
pub fn describe(plan: &Plan) -> String {
    let mut s = String::new();
    let e = plan.experiment();
    let _ = write!(
        s,
        "{}\ndomain {} (iceoryx2 prefix aware_{}_)\nexperiment: {} x ({} habituation + {} recorded) episodes, seed {}, speed x{}\n\nprocesses in start order:\n",
        match &plan.file {
            Some(f) => format!("launch file {}", f.display()),
            None => "a plan built in code".to_string(),
        },
        plan.domain,
        plan.domain,
        crate::counted(e.participants, "participant"),
        e.session.habituation_episodes,
        e.session.episodes,
        e.seed,
        plan.speed
    );
    for p in &plan.processes {
        let what = match p.builtin_name() {
            Some(b) => format!("built-in {b}"),
            None => format!("{} {}", p.program.display(), p.args.join(" ")),
        };
        let restart = match p.restart {
            Restart::Never => "never".to_string(),
            Restart::OnFailure {
                max_restarts,
                backoff_ms,
            } => {
                format!("on failure, up to {max_restarts} times, backoff {backoff_ms} ms doubling")
            }
        };
        let _ = writeln!(
            s,
            "  {:<12} {what}\n               publishes:  {}\n               subscribes: {}\n               needs:      {}\n               restart:    {restart}{}",
            p.name,
            list(&p.publishes),
            list(&p.subscribes),
            list(&p.needs),
            if p.required { ", required" } else { "" }
        );
        if !p.cpus.is_empty() || p.scheduling != Scheduling::Inherit {
            let cpus = if p.cpus.is_empty() {
                "any CPU".to_string()
            } else {
                format!("CPUs {:?}", p.cpus)
            };
            let sched = match p.scheduling {
                Scheduling::Fifo(q) => format!("SCHED_FIFO {q}"),
                Scheduling::Nice(n) => format!("ordinary, nice {n}"),
                Scheduling::Inherit | Scheduling::Ordinary => "ordinary".to_string(),
            };
            let _ = writeln!(s, "               runs on:    {cpus}, {sched}");
        }
    }
    s.push_str("\nservices:\n");
    let mut all: Vec<String> = plan
        .processes
        .iter()
        .flat_map(|p| p.publishes.clone())
        .collect();
    all.sort();
    all.dedup();
    let launcher = launcher_subscribes();
    for service in all {
        let by = |f: &dyn Fn(&ProcessPlan) -> &Vec<String>| -> Vec<String> {
            plan.processes
                .iter()
                .filter(|p| f(p).contains(&service))
                .map(|p| p.name.clone())
                .collect()
        };
        let type_name = services::find(&service).map_or("(custom)", |s| s.type_name);
        let mut subs = by(&|p| &p.subscribes);
        if launcher.contains(&service.as_str()) {
            subs.push("launcher".into());
        }
        let _ = writeln!(
            s,
            "  {service:<26} {type_name:<26} published by {}; subscribed by {}",
            by(&|p| &p.publishes).join(", "),
            list(&subs),
        );
    }
    s
}

/// The graph as DOT: processes as boxes, services as notes, what a process needs solid and
/// what it only listens to dashed.
pub fn dot(plan: &Plan) -> String {
    let mut s = String::from("digraph aware {\n  rankdir=LR;\n  node [fontname=\"Helvetica\"];\n");
    for p in &plan.processes {
        let _ = writeln!(s, "  \"{}\" [shape=box, style=rounded];", p.name);
        for out in &p.publishes {
            let _ = writeln!(
                s,
                "  \"{out}\" [shape=note, fontsize=10];\n  \"{}\" -> \"{out}\";",
                p.name
            );
        }
        for sub in &p.subscribes {
            let style = if p.needs.contains(sub) {
                "solid"
            } else {
                "dashed"
            };
            let _ = writeln!(s, "  \"{sub}\" -> \"{}\" [style={style}];", p.name);
        }
    }
    s.push_str("}\n");
    s
}
