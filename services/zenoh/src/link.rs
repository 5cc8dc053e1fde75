//! The links of a bridge to the other sides of the site: which are up, which went down and
//! since when, and each side's experiment clock as this one sees it. Pure: the times are
//! arguments.

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

/// What a bridge answers on its clock key: its experiment clock now, its speed, and what
/// experiment it runs (two sides of one session run the same one).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ClockFacts {
    pub now_ns: u64,
    pub speed: f64,
    pub experiment: String,
}

/// One reading of another side's clock: this side's experiment time when the question left
/// and when the answer came, and the other's time in the answer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Reading {
    pub asked_ns: u64,
    pub remote_ns: u64,
    pub answered_ns: u64,
}

/// How far the other side's experiment clock is behind this one's (add it to a remote time
/// to get a local one), from the reading with the shortest round trip, taken as symmetric
/// (Cristian's algorithm); its error is at most half that round trip.
pub fn offset(readings: &[Reading]) -> Option<(i64, u64)> {
    let best = readings
        .iter()
        .filter(|r| r.answered_ns >= r.asked_ns)
        .min_by_key(|r| r.answered_ns - r.asked_ns)?;
    let round_trip = best.answered_ns - best.asked_ns;
    let mid = best.asked_ns + round_trip / 2;
    Some((mid as i64 - best.remote_ns as i64, round_trip))
}

/// What became of a link.
#[derive(Debug, Clone, PartialEq)]
pub enum Change {
    /// The side's bridge appeared for the first time.
    Joined,
    /// It came back after it was gone for this long.
    Back(Duration),
    /// It went away.
    Lost,
    /// Nothing new.
    Same,
}

#[derive(Debug, Clone)]
struct Link {
    up: bool,
    down_since: Option<Instant>,
    given_up: bool,
    offset_ns: Option<i64>,
}

/// Every other side this bridge has seen.
#[derive(Debug, Clone, Default)]
pub struct Links {
    sides: BTreeMap<String, Link>,
}

impl Links {
    /// `side`'s token appeared (`up`) or went away, at `now`.
    pub fn seen(&mut self, side: &str, up: bool, now: Instant) -> Change {
        let link = self.sides.entry(side.to_string());
        let link = match link {
            std::collections::btree_map::Entry::Vacant(v) => {
                if !up {
                    return Change::Same;
                }
                v.insert(Link {
                    up: true,
                    down_since: None,
                    given_up: false,
                    offset_ns: None,
                });
                return Change::Joined;
            }
            std::collections::btree_map::Entry::Occupied(o) => o.into_mut(),
        };
        match (link.up, up) {
            (false, true) => {
                link.up = true;
                // Its bridge may have restarted: read its clock again.
                link.offset_ns = None;
                link.given_up = false;
                let gone = link.down_since.take().map(|t| now - t).unwrap_or_default();
                Change::Back(gone)
            }
            (true, false) => {
                link.up = false;
                link.down_since = Some(now);
                Change::Lost
            }
            _ => Change::Same,
        }
    }

    /// `side` should be there and is not (yet), since `now`: a bridge restarted during a
    /// session expects the sides it requires, which may have gone meanwhile.
    pub fn expect(&mut self, side: &str, now: Instant) {
        self.sides.entry(side.to_string()).or_insert(Link {
            up: false,
            down_since: Some(now),
            given_up: false,
            offset_ns: None,
        });
    }

    /// Whether every one of `sides` is up.
    pub fn all_up(&self, sides: &[String]) -> bool {
        sides
            .iter()
            .all(|s| self.sides.get(s).is_some_and(|l| l.up))
    }

    /// The sides down for longer than `timeout` at `now`, each said once.
    pub fn expired(&mut self, timeout: Duration, now: Instant) -> Vec<String> {
        let mut out = Vec::new();
        for (side, link) in &mut self.sides {
            if !link.up && !link.given_up && link.down_since.is_some_and(|t| now - t >= timeout) {
                link.given_up = true;
                out.push(side.clone());
            }
        }
        out
    }

    /// `side`'s clock offset, if it was read since the link came up.
    pub fn offset(&self, side: &str) -> Option<i64> {
        self.sides.get(side)?.offset_ns
    }

    pub fn set_offset(&mut self, side: &str, offset_ns: i64) {
        if let Some(l) = self.sides.get_mut(side) {
            l.offset_ns = Some(offset_ns);
        }
    }

    /// The sides up now.
    pub fn up(&self) -> Vec<&str> {
        self.sides
            .iter()
            .filter(|(_, l)| l.up)
            .map(|(s, _)| s.as_str())
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_offset_comes_from_the_shortest_round_trip() {
        // The remote clock is 1000 behind; the second reading is the quick one.
        let r = [
            Reading {
                asked_ns: 10_000,
                remote_ns: 9_500,
                answered_ns: 11_000,
            },
            Reading {
                asked_ns: 20_000,
                remote_ns: 19_010,
                answered_ns: 20_020,
            },
        ];
        assert_eq!(offset(&r), Some((1_000, 20)));
        assert_eq!(offset(&[]), None);
    }

    #[test]
    fn a_link_that_stays_down_expires_once_and_a_return_is_timed() {
        let t0 = Instant::now();
        let s = |ms| t0 + Duration::from_millis(ms);
        let mut links = Links::default();
        assert_eq!(links.seen("board", false, s(0)), Change::Same);
        assert!(!links.all_up(&["board".into()]));
        assert_eq!(links.seen("board", true, s(0)), Change::Joined);
        links.set_offset("board", 5);
        assert!(links.all_up(&["board".into()]));
        assert_eq!(links.seen("board", true, s(1)), Change::Same);
        assert_eq!(links.seen("board", false, s(100)), Change::Lost);
        assert!(links.expired(Duration::from_millis(500), s(400)).is_empty());
        assert_eq!(
            links.seen("board", true, s(350)),
            Change::Back(Duration::from_millis(250))
        );
        assert_eq!(links.offset("board"), None, "read again after a return");
        links.seen("board", false, s(1000));
        assert_eq!(
            links.expired(Duration::from_millis(500), s(1600)),
            vec!["board".to_string()]
        );
        assert!(
            links
                .expired(Duration::from_millis(500), s(1700))
                .is_empty()
        );
        assert!(links.up().is_empty());
        // A side expected from the start that never comes expires too; one that comes joins.
        links.expect("robot", s(0));
        links.expect("python", s(0));
        assert_eq!(
            links.seen("python", true, s(10)),
            Change::Back(Duration::from_millis(10))
        );
        assert_eq!(
            links.expired(Duration::from_millis(500), s(2000)),
            vec!["robot".to_string()]
        );
    }
}
