//! One hypothesis θ of the filter: the human's most probable state and its probability, the
//! buttons it knows (with when it learnt each), and whether it knows the robot's choice.

use super::config::MAX_MEM;
use crate::task::{EdgeId, StateId};

/// How a known button was learnt, and its place in what was learnt at once (the first along
/// the path first): a tag per button, `source * 16 + position`.
pub(crate) mod source {
    /// The 3 s preview of the task.
    pub(crate) const PREVIEW: u8 = 0;
    /// Task gathering (or a task display shown unasked).
    pub(crate) const TASK: u8 = 1;
    /// The state display.
    pub(crate) const STATE: u8 = 2;
    /// For a fully informed human (the SA's reference).
    pub(crate) const TRUTH: u8 = 3;

    /// Set on a button of the path the human chose on a task display; a later display of
    /// the same button keeps it.
    pub(crate) const ON_PATH: u8 = 0x80;

    pub(crate) fn tag(source: u8, position: usize) -> u8 {
        (source & 0x7) * 16 + (position.min(15) as u8)
    }

    pub(crate) fn of(tag: u8) -> u8 {
        (tag & 0x7f) / 16
    }

    pub(crate) fn position(tag: u8) -> u8 {
        tag % 16
    }

    pub(crate) fn on_path(tag: u8) -> bool {
        tag & ON_PATH != 0
    }
}

/// The buttons one hypothesis says the human knows, in edge order.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Known {
    pub(crate) len: u8,
    pub(crate) edges: [u16; MAX_MEM],
    pub(crate) since_ns: [u64; MAX_MEM],
    /// How each was learnt ([`source::tag`]).
    pub(crate) tags: [u8; MAX_MEM],
}

impl Known {
    pub(crate) const EMPTY: Known = Known {
        len: 0,
        edges: [0; MAX_MEM],
        since_ns: [0; MAX_MEM],
        tags: [0; MAX_MEM],
    };

    /// Each known button with when and how it was learnt.
    pub(crate) fn items(&self) -> impl Iterator<Item = (EdgeId, u64, u8)> + '_ {
        (0..usize::from(self.len)).map(|i| (EdgeId(self.edges[i]), self.since_ns[i], self.tags[i]))
    }

    pub(crate) fn iter(&self) -> impl Iterator<Item = (EdgeId, u64)> + '_ {
        (0..usize::from(self.len)).map(|i| (EdgeId(self.edges[i]), self.since_ns[i]))
    }

    pub(crate) fn position(&self, e: EdgeId) -> Option<usize> {
        self.edges[..usize::from(self.len)]
            .iter()
            .position(|&x| x == e.0)
    }

    pub(crate) fn contains(&self, e: EdgeId) -> Option<u64> {
        self.position(e).map(|i| self.since_ns[i])
    }

    pub(crate) fn remove(&mut self, e: EdgeId) {
        if let Some(i) = self.position(e) {
            let n = usize::from(self.len);
            // Slot by slot over the whole (fixed) arrays: a few moves, where `copy_within` on
            // these short slices called memmove three times (a task display inserts a few
            // buttons into every hypothesis it splits).
            let old = *self;
            for j in 0..MAX_MEM {
                if j + 1 < n && j >= i {
                    self.edges[j] = old.edges[j + 1];
                    self.since_ns[j] = old.since_ns[j + 1];
                    self.tags[j] = old.tags[j + 1];
                } else if j + 1 == n {
                    // Clear the vacated slot: equal sets must compare equal, whole arrays
                    // included.
                    self.edges[j] = 0;
                    self.since_ns[j] = 0;
                    self.tags[j] = 0;
                }
            }
            self.len -= 1;
        }
    }

    /// A new plan: no button is on the chosen path any more (until the new one is learnt).
    pub(crate) fn clear_path(&mut self) {
        for t in self.tags.iter_mut() {
            *t &= !source::ON_PATH;
        }
    }

    /// Adds (or refreshes) `e`, learnt as `tag` says; when full, the oldest is forgotten.
    pub(crate) fn insert(&mut self, e: EdgeId, t_ns: u64, capacity: usize, tag: u8) {
        let kept = self
            .position(e)
            .map_or(0, |i| self.tags[i] & source::ON_PATH);
        let tag = tag | kept;
        self.remove(e);
        if usize::from(self.len) >= capacity {
            let n = usize::from(self.len);
            if n == 0 {
                return;
            }
            let oldest = (0..n)
                .min_by_key(|&i| (self.since_ns[i], self.edges[i]))
                .unwrap_or(0);
            self.remove(EdgeId(self.edges[oldest]));
        }
        // Keep edge order so that equal sets compare equal.
        let n = usize::from(self.len);
        let at = self.edges[..n].iter().position(|&x| x > e.0).unwrap_or(n);
        // Those after it move up one, slot by slot (as in `remove`).
        assert!(
            n < MAX_MEM,
            "a full set takes no button without forgetting one"
        );
        let old = *self;
        for j in 0..MAX_MEM {
            if j > at && j <= n {
                self.edges[j] = old.edges[j - 1];
                self.since_ns[j] = old.since_ns[j - 1];
                self.tags[j] = old.tags[j - 1];
            }
        }
        self.edges[at] = e.0;
        self.since_ns[at] = t_ns;
        self.tags[at] = tag;
        self.len += 1;
    }
}

/// One weighted hypothesis θ.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Hypothesis {
    pub(crate) weight: f64,
    pub(crate) mu_s: StateId,
    pub(crate) alpha_s: f64,
    pub(crate) robot_known: bool,
    pub(crate) known: Known,
}

impl Hypothesis {
    pub(crate) fn same_parameters(&self, other: &Hypothesis) -> bool {
        self.mu_s == other.mu_s
            && self.alpha_s.to_bits() == other.alpha_s.to_bits()
            && self.robot_known == other.robot_known
            && self.known == other.known
    }

    pub(crate) fn order(&self, other: &Hypothesis) -> std::cmp::Ordering {
        self.mu_s
            .cmp(&other.mu_s)
            .then(self.alpha_s.total_cmp(&other.alpha_s))
            .then(self.robot_known.cmp(&other.robot_known))
            .then(self.known.len.cmp(&other.known.len))
            .then(self.known.edges.cmp(&other.known.edges))
            .then(self.known.since_ns.cmp(&other.known.since_ns))
            .then(self.known.tags.cmp(&other.known.tags))
    }
}
