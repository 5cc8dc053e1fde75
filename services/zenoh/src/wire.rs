//! What crosses the link and the bookkeeping of what came over it: key expressions, the
//! service patterns of a bridge's configuration, the attachment every sample carries, and the
//! importer's verdict on a sample (refused by type name, duplicate, or taken with the gap
//! before it counted). Pure: tested without Zenoh or iceoryx2.

use std::collections::HashMap;

use aware_interfaces::services;

/// A bridge's services are named without their `aware/` prefix under the site:
/// `aware/task/events` of site `lab` travels on `aware/lab/task/events`.
fn rest(service: &str) -> &str {
    service.strip_prefix("aware/").unwrap_or(service)
}

/// The key expression of a service's samples (the codec's bytes).
pub fn data_key(site: &str, service: &str) -> String {
    format!("aware/{site}/{}", rest(service))
}

/// The key expression of a service's named JSON mirror.
pub fn json_key(site: &str, service: &str) -> String {
    format!("aware/{site}/json/{}", rest(service))
}

/// The liveliness token of the bridge `side`: present while its link is up.
pub fn token_key(site: &str, side: &str) -> String {
    format!("aware/{site}/bridge/{side}")
}

/// Every bridge's token of the site.
pub fn tokens_key(site: &str) -> String {
    format!("aware/{site}/bridge/*")
}

/// Where the bridge `side` answers with its experiment clock.
pub fn clock_key(site: &str, side: &str) -> String {
    format!("aware/{site}/bridge/{side}/clock")
}

/// Where the bridge `side` answers with what it keeps of `service`'s recent past (the running
/// episode: what a reconnecting importer hands over again).
pub fn history_key(site: &str, side: &str, service: &str) -> String {
    format!("aware/{site}/bridge/{side}/history/{}", rest(service))
}

/// The side whose token `key` is.
pub fn side_of_token<'a>(site: &str, key: &'a str) -> Option<&'a str> {
    key.strip_prefix("aware/")?
        .strip_prefix(site)?
        .strip_prefix("/bridge/")
        .filter(|s| !s.is_empty() && !s.contains('/'))
}

/// The Zenoh encoding of a service's samples: the codec's bytes with the versioned type name
/// as its schema (`application/octet-stream;aware.TaskEvent.v1`).
pub fn encoding_of(type_name: &str) -> String {
    format!("application/octet-stream;{type_name}")
}

/// A name that may be one chunk of a key expression: a site or a side.
pub fn check_chunk(what: &str, name: &str) -> Result<(), String> {
    let ok = !name.is_empty()
        && name.len() <= 64
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_');
    if ok {
        Ok(())
    } else {
        Err(format!(
            "{what} {name:?}: use letters, digits, '-' and '_' (one chunk of a key expression)"
        ))
    }
}

/// Whether `pattern` names `service`: segments by `/`, `*` one segment, `**` all the rest.
pub fn matches(pattern: &str, service: &str) -> bool {
    let mut p = pattern.split('/');
    let mut s = service.split('/');
    loop {
        match (p.next(), s.next()) {
            (Some("**"), _) => return true,
            (Some("*"), Some(_)) => {}
            (Some(a), Some(b)) if a == b => {}
            (None, None) => return true,
            _ => return false,
        }
    }
}

/// The services a bridge may carry: all but the ready messages, which belong to each graph
/// (its launcher waits for its own processes).
pub fn bridgeable() -> Vec<&'static str> {
    services::ALL
        .iter()
        .map(|s| s.name)
        .filter(|n| *n != services::LAUNCH_READY.name())
        .collect()
}

/// The services `patterns` name, in the graph's order; a pattern that names none is an
/// error that lists what there is (`what`: "export" or "import").
pub fn expand(what: &str, patterns: &[String]) -> Result<Vec<&'static str>, String> {
    let all = bridgeable();
    for p in patterns {
        if p == services::LAUNCH_READY.name() {
            return Err(format!(
                "{what}: {p} is each graph's own (its launcher waits for its processes) and is not bridged"
            ));
        }
        if !all.iter().any(|s| matches(p, s)) {
            return Err(format!(
                "{what}: {p:?} names no service (they are: {}; '*' is one segment, '**' the rest)",
                all.join(", ")
            ));
        }
    }
    Ok(all
        .into_iter()
        .filter(|s| patterns.iter().any(|p| matches(p, s)))
        .collect())
}

/// What a bridge attaches to every sample it exports: who sent it (its side, and an
/// incarnation that changes when the bridge restarts) and its number on its service, so that
/// an importer drops duplicates and counts gaps.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Attachment {
    pub incarnation: u64,
    pub counter: u64,
    pub side: String,
}

impl Attachment {
    /// Little-endian incarnation, counter, then the side's name in UTF-8.
    pub fn encode(&self) -> Vec<u8> {
        let mut out = Vec::with_capacity(16 + self.side.len());
        out.extend_from_slice(&self.incarnation.to_le_bytes());
        out.extend_from_slice(&self.counter.to_le_bytes());
        out.extend_from_slice(self.side.as_bytes());
        out
    }

    pub fn decode(bytes: &[u8]) -> Result<Attachment, String> {
        if bytes.len() < 17 {
            return Err(format!(
                "an attachment of {} bytes (an aware bridge attaches at least 17)",
                bytes.len()
            ));
        }
        let word = |i: usize| {
            let mut w = [0u8; 8];
            w.copy_from_slice(&bytes[i..i + 8]);
            u64::from_le_bytes(w)
        };
        let side = std::str::from_utf8(&bytes[16..])
            .map_err(|_| "an attachment whose side is not UTF-8".to_string())?;
        Ok(Attachment {
            incarnation: word(0),
            counter: word(8),
            side: side.to_string(),
        })
    }
}

/// How many of a service's last samples an exporter keeps for an importer that (re)links:
/// what a late iceoryx2 subscriber gets (`aware_runtime::history_of`: tasks, the running
/// episode's events), and the session's last control messages (so that a bridge restarted
/// near the end still hears that the session ended).
pub fn kept(service: &str) -> usize {
    if service == services::LAUNCH_CONTROL.name() {
        8
    } else {
        aware_runtime::history_of(service)
    }
}

/// The last samples an exporter sent of one service, with their attachments, as many as a
/// late subscriber of the local service would get (`aware_runtime::history_of`).
#[derive(Debug, Clone, Default)]
pub struct Recent {
    depth: usize,
    samples: std::collections::VecDeque<(Vec<u8>, Vec<u8>)>,
}

impl Recent {
    pub fn new(depth: usize) -> Recent {
        Recent {
            depth,
            samples: std::collections::VecDeque::with_capacity(depth),
        }
    }

    /// Keeps a sent sample (its bytes and attachment), forgetting the oldest beyond the depth.
    pub fn keep(&mut self, bytes: &[u8], attachment: &[u8]) {
        if self.depth == 0 {
            return;
        }
        if self.samples.len() == self.depth {
            self.samples.pop_front();
        }
        self.samples
            .push_back((bytes.to_vec(), attachment.to_vec()));
    }

    /// Oldest first.
    pub fn samples(&self) -> impl Iterator<Item = &(Vec<u8>, Vec<u8>)> {
        self.samples.iter()
    }
}

/// What the importer does with a sample.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Verdict {
    /// Publish it; `gap` samples of its sender on this service never came before it.
    Take { side: String, gap: u64 },
    /// It came already (dropped).
    Duplicate,
    /// Not a message this build can take: why.
    Refuse(String),
}

/// The importer's record of what came, per service and sender.
#[derive(Debug, Default)]
pub struct Inbound {
    last: HashMap<(String, String), (u64, u64)>,
    pub taken: u64,
    pub gaps: u64,
    pub duplicates: u64,
    pub refused: u64,
}

impl Inbound {
    /// Judges a sample of `service` (whose messages are `type_name` in this build) that came
    /// with `encoding` and `attachment`.
    pub fn judge(
        &mut self,
        service: &str,
        type_name: &str,
        encoding: &str,
        attachment: Option<&[u8]>,
    ) -> Verdict {
        let verdict = self.verdict(service, type_name, encoding, attachment);
        match &verdict {
            Verdict::Take { gap, .. } => {
                self.taken += 1;
                self.gaps += gap;
            }
            Verdict::Duplicate => self.duplicates += 1,
            Verdict::Refuse(_) => self.refused += 1,
        }
        verdict
    }

    fn verdict(
        &self,
        service: &str,
        type_name: &str,
        encoding: &str,
        attachment: Option<&[u8]>,
    ) -> Verdict {
        let expected = encoding_of(type_name);
        if encoding != expected {
            let got = encoding
                .strip_prefix("application/octet-stream;")
                .unwrap_or(encoding);
            return Verdict::Refuse(format!(
                "{service}: a message of type {got}, this build has {type_name} (another version of aware on the other side?)"
            ));
        }
        let Some(bytes) = attachment else {
            return Verdict::Refuse(format!(
                "{service}: a sample without an aware bridge's attachment (only bridges publish on this key)"
            ));
        };
        let a = match Attachment::decode(bytes) {
            Ok(a) => a,
            Err(e) => return Verdict::Refuse(format!("{service}: {e}")),
        };
        let gap = match self.last.get(&(service.to_string(), a.side.clone())) {
            Some(&(inc, last)) if inc == a.incarnation => {
                if a.counter <= last {
                    return Verdict::Duplicate;
                }
                a.counter - last - 1
            }
            // A sender's first sample, or its first since it restarted: its numbering is new.
            _ => 0,
        };
        Verdict::Take { side: a.side, gap }
    }

    /// Records that the sample judged taken was published.
    pub fn published(&mut self, service: &str, attachment: &Attachment) {
        self.last.insert(
            (service.to_string(), attachment.side.clone()),
            (attachment.incarnation, attachment.counter),
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_carry_the_site_and_the_service() {
        assert_eq!(
            data_key("lab", "aware/task/events"),
            "aware/lab/task/events"
        );
        assert_eq!(
            json_key("lab", "aware/belief/estimate"),
            "aware/lab/json/belief/estimate"
        );
        assert_eq!(
            side_of_token("lab", "aware/lab/bridge/board"),
            Some("board")
        );
        assert_eq!(side_of_token("lab", "aware/lab2/bridge/board"), None);
        assert_eq!(side_of_token("lab", "aware/lab/bridge/board/clock"), None);
        assert!(check_chunk("site", "lab-1").is_ok());
        assert!(check_chunk("site", "a/b").is_err());
        assert!(check_chunk("side", "").is_err());
        assert!(check_chunk("side", "x*").is_err());
    }

    #[test]
    fn patterns_name_services_by_segments() {
        assert!(matches("aware/task/*", "aware/task/events"));
        assert!(!matches("aware/task/*", "aware/board/buttons"));
        assert!(matches("aware/**", "aware/board/buttons"));
        assert!(matches("aware/board/buttons", "aware/board/buttons"));
        assert!(!matches("aware/board", "aware/board/buttons"));
        let task = expand("export", &["aware/task/*".into()]).unwrap();
        assert_eq!(
            task,
            ["aware/task/graph", "aware/task/events", "aware/task/screen"]
        );
        let all = expand("export", &["aware/**".into()]).unwrap();
        assert!(!all.contains(&"aware/launch/ready"));
        let e = expand("import", &["aware/board/button".into()]).unwrap_err();
        assert!(
            e.contains("names no service") && e.contains("aware/board/buttons"),
            "{e}"
        );
        assert!(expand("import", &["aware/launch/ready".into()]).is_err());
    }

    #[test]
    fn recent_keeps_the_last_samples_in_order() {
        let mut r = Recent::new(2);
        for i in 0..3u8 {
            r.keep(&[i], &[i, i]);
        }
        let kept: Vec<u8> = r.samples().map(|(b, _)| b[0]).collect();
        assert_eq!(kept, [1, 2]);
        let mut none = Recent::new(0);
        none.keep(&[1], &[1]);
        assert_eq!(none.samples().count(), 0);
    }

    #[test]
    fn an_attachment_round_trips_and_a_short_one_is_refused() {
        let a = Attachment {
            incarnation: 7,
            counter: 42,
            side: "board".into(),
        };
        assert_eq!(Attachment::decode(&a.encode()).unwrap(), a);
        assert!(Attachment::decode(&[1, 2, 3]).is_err());
    }

    fn att(incarnation: u64, counter: u64) -> Vec<u8> {
        Attachment {
            incarnation,
            counter,
            side: "robot".into(),
        }
        .encode()
    }

    #[test]
    fn the_importer_refuses_other_versions_drops_duplicates_and_counts_gaps() {
        let mut inbound = Inbound::default();
        let ty = "aware.TaskEvent.v1";
        let enc = encoding_of(ty);
        let svc = "aware/task/events";
        let take = |inbound: &mut Inbound, inc, n| {
            let bytes = att(inc, n);
            let v = inbound.judge(svc, ty, &enc, Some(&bytes));
            if let Verdict::Take { .. } = v {
                inbound.published(svc, &Attachment::decode(&bytes).unwrap());
            }
            v
        };
        assert_eq!(
            take(&mut inbound, 1, 1),
            Verdict::Take {
                side: "robot".into(),
                gap: 0
            }
        );
        assert_eq!(take(&mut inbound, 1, 1), Verdict::Duplicate);
        assert_eq!(
            take(&mut inbound, 1, 4),
            Verdict::Take {
                side: "robot".into(),
                gap: 2
            }
        );
        // The sender restarted: a new numbering, no gap.
        assert_eq!(
            take(&mut inbound, 2, 1),
            Verdict::Take {
                side: "robot".into(),
                gap: 0
            }
        );
        let v2 = inbound.judge(
            svc,
            ty,
            &encoding_of("aware.TaskEvent.v2"),
            Some(&att(2, 2)),
        );
        let Verdict::Refuse(why) = v2 else {
            panic!("{v2:?}")
        };
        assert!(why.contains("aware.TaskEvent.v2") && why.contains("aware.TaskEvent.v1"));
        assert!(matches!(
            inbound.judge(svc, ty, &enc, None),
            Verdict::Refuse(_)
        ));
        assert_eq!(
            (
                inbound.taken,
                inbound.gaps,
                inbound.duplicates,
                inbound.refused
            ),
            (3, 2, 1, 2)
        );
    }
}
