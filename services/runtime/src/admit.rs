//! Who may publish on a service of the graph. The launcher declares, for every service that a
//! process of its plan publishes, the processes that publish it (their nodes carry their
//! names), and hands the list to every process it starts ([`PUBLISHERS_ENV`]). A subscriber
//! of such a service takes samples only from those nodes: a sample of any other publisher —
//! a neighbour's process in the same domain, a stray tool — is rejected, counted and logged
//! with its source (node name and pid), and never reaches the process's step. A service the
//! launcher does not name, and every service of a process it did not start, admits anyone.
//!
//! A node is known by its name: a process of the same user that takes a graph process's name
//! is not told apart (the domain's files, no wider than the user, are that boundary). A
//! publisher that cannot be looked up — gone before its first sample was read, its node not
//! readable yet — is not known to be foreign and its sample is taken.

use std::cell::{Cell, RefCell};
use std::collections::BTreeMap;
use std::fmt::Debug;

use iceoryx2::identifiers::UniquePublisherId;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::PortFactory as _;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory;

/// The environment variable that carries the graph's publishers: `service=name,name;…`.
pub const PUBLISHERS_ENV: &str = "AWARE_PUBLISHERS";

/// The publishers a graph declares: for each service, the names of the nodes that may
/// publish on it.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Admission {
    services: BTreeMap<String, Vec<String>>,
}

impl Admission {
    /// What the launcher handed this process (none: every service admits anyone).
    pub fn from_env() -> Admission {
        std::env::var(PUBLISHERS_ENV)
            .map(|s| Admission::parse(&s))
            .unwrap_or_default()
    }

    /// Reads [`Admission::render`]'s form; empty parts are skipped.
    pub fn parse(text: &str) -> Admission {
        let mut out = Admission::default();
        for part in text.split(';') {
            let Some((service, names)) = part.split_once('=') else {
                continue;
            };
            for name in names.split(',').filter(|n| !n.is_empty()) {
                out.admit(service, name);
            }
        }
        out
    }

    /// The form [`Admission::parse`] reads (service and node names hold no `=`, `,` or `;`:
    /// iceoryx2 service names are paths, node names the launch file's, checked there).
    pub fn render(&self) -> String {
        self.services
            .iter()
            .map(|(service, names)| format!("{service}={}", names.join(",")))
            .collect::<Vec<_>>()
            .join(";")
    }

    /// Node `name` may publish on `service`.
    pub fn admit(&mut self, service: &str, name: &str) {
        let names = self.services.entry(service.to_string()).or_default();
        if !names.iter().any(|n| n == name) {
            names.push(name.to_string());
        }
    }

    /// Who may publish on `service`, if the graph says.
    pub fn of(&self, service: &str) -> Option<&[String]> {
        self.services.get(service).map(Vec::as_slice)
    }

    pub fn is_empty(&self) -> bool {
        self.services.is_empty()
    }
}

/// A publisher that is not the graph's: its source as the log names it, and how many of its
/// samples were rejected.
type Foreign = (String, u64);

/// A subscriber's check of every sample's publisher. The verdict on each publisher is kept;
/// the service's publishers are looked up again only when their number changes or a sample
/// comes from one not seen yet (a node lookup reads the domain's node files, once per new
/// publisher, never per sample).
pub(crate) struct Guard<T: ZeroCopySend + Debug + 'static> {
    service: &'static str,
    admitted: Vec<String>,
    factory: PortFactory<ipc::Service, T, ()>,
    config: iceoryx2::config::Config,
    /// Each publisher seen: `None` if admitted, else its source as the log names it, and
    /// how many of its samples were rejected.
    verdicts: RefCell<Vec<(UniquePublisherId, Option<Foreign>)>>,
    publishers: Cell<usize>,
    rejected: Cell<u64>,
}

impl<T: ZeroCopySend + Debug + 'static> Guard<T> {
    pub(crate) fn new(
        service: &'static str,
        admitted: &[String],
        factory: PortFactory<ipc::Service, T, ()>,
        config: iceoryx2::config::Config,
    ) -> Guard<T> {
        let guard = Guard {
            service,
            admitted: admitted.to_vec(),
            factory,
            config,
            verdicts: RefCell::new(Vec::new()),
            publishers: Cell::new(usize::MAX),
            rejected: Cell::new(0),
        };
        guard.refresh();
        guard
    }

    /// Samples rejected so far.
    pub(crate) fn rejected(&self) -> u64 {
        self.rejected.get()
    }

    /// Before a drain: learn of publishers that came since the last look.
    pub(crate) fn look(&self) {
        if self.factory.dynamic_config().number_of_publishers() != self.publishers.get() {
            self.refresh();
        }
    }

    /// Whether a sample of `origin` is taken; a rejected one is counted and logged.
    pub(crate) fn admits(&self, origin: UniquePublisherId) -> bool {
        if self.find(origin).is_none() {
            self.refresh();
        }
        let mut verdicts = self.verdicts.borrow_mut();
        // One that could not be looked up (gone before, or its node not readable yet) is
        // not known to be foreign: taken, and looked up again with its next sample.
        let Some(at) = verdicts.iter().position(|(id, _)| *id == origin) else {
            return true;
        };
        let Some((source, count)) = &mut verdicts[at].1 else {
            return true;
        };
        *count += 1;
        self.rejected.set(self.rejected.get() + 1);
        if *count <= 3 || count.is_multiple_of(100) {
            tracing::warn!(
                service = self.service,
                source = source.as_str(),
                rejected = *count,
                "rejected a sample from {source}: not a publisher of this graph (it admits {})",
                self.admitted.join(", ")
            );
        }
        false
    }

    fn find(&self, origin: UniquePublisherId) -> Option<bool> {
        self.verdicts
            .borrow()
            .iter()
            .find(|(id, _)| *id == origin)
            .map(|(_, v)| v.is_none())
    }

    /// Looks up every publisher of the service not judged yet: its node's name decides.
    fn refresh(&self) {
        let mut fresh = Vec::new();
        let dynamic = self.factory.dynamic_config();
        self.publishers.set(dynamic.number_of_publishers());
        {
            let verdicts = self.verdicts.borrow();
            dynamic.list_publishers(|p| {
                if !verdicts.iter().any(|(id, _)| *id == p.publisher_id) {
                    fresh.push((p.publisher_id, p.node_id));
                }
                CallbackProgression::Continue
            });
        }
        if fresh.is_empty() {
            return;
        }
        let names = crate::live_node_list(&self.config);
        let mut verdicts = self.verdicts.borrow_mut();
        for (publisher, node) in fresh {
            let verdict = match names.iter().find(|(n, _, _)| *n == node) {
                Some((_, name, _)) if self.admitted.iter().any(|a| a == name) => None,
                Some((_, name, pid)) if !name.is_empty() => {
                    Some((format!("node {name:?} (pid {pid})"), 0))
                }
                // Not alive, or its name not readable (yet): judged when next seen.
                _ => {
                    self.publishers.set(usize::MAX);
                    continue;
                }
            };
            verdicts.push((publisher, verdict));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_declaration_survives_its_text_form() {
        let mut a = Admission::default();
        a.admit("aware/task/events", "task-server");
        a.admit("aware/board/buttons", "board");
        a.admit("aware/board/buttons", "player");
        a.admit("aware/board/buttons", "board");
        let text = a.render();
        assert_eq!(
            text,
            "aware/board/buttons=board,player;aware/task/events=task-server"
        );
        assert_eq!(Admission::parse(&text), a);
        assert_eq!(
            a.of("aware/board/buttons"),
            Some(&["board".to_string(), "player".to_string()][..])
        );
        assert_eq!(a.of("aware/arm/motion"), None);
        assert!(Admission::parse("").is_empty());
        assert!(Admission::parse("nonsense;x=").is_empty());
    }
}
