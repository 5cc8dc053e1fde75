//! What the filter precomputes of a task at the start of an episode.

use super::config::FilterConfig;
use crate::task::{Actor, EdgeId, StateId, TaskGraph};

/// Tables of one task, computed once per episode.
#[derive(Debug, Clone, Default)]
pub(crate) struct TaskTables {
    /// For each state, the human edge of each colour.
    pub(crate) human_edge: Vec<[Option<EdgeId>; 9]>,
    /// How many states have a human edge of each colour.
    pub(crate) human_colour_states: [usize; 9],
    /// The distinct targets of the human edges of each colour.
    pub(crate) colour_targets: Vec<Vec<StateId>>,
    pub(crate) robot_states: usize,
    /// The most probable states after a robot press from an unknown robot state, and their
    /// probability (the robot picks uniformly, each robot state alike).
    pub(crate) robot_modes: Vec<StateId>,
    pub(crate) robot_mode_p: f64,
    /// For each state: the human-button prefixes a task display leads the human to memorise,
    /// with their probability.
    pub(crate) memorise: Vec<Vec<Prefix>>,
    /// The cost to go from each state when every button is known (for the cost-to-go Q).
    pub(crate) value_all_known: Vec<f64>,
}

impl TaskTables {
    pub(crate) fn build(
        task: &TaskGraph,
        config: &FilterConfig,
        max_prefixes: usize,
    ) -> TaskTables {
        let n_mem = config.n_mem;
        let n = task.n_states();
        let mut human_edge = vec![[None; 9]; n];
        let mut human_colour_states = [0usize; 9];
        let mut colour_targets = vec![Vec::new(); 9];
        for (i, e) in task.edges().iter().enumerate() {
            if e.actor == Actor::Human {
                human_edge[e.from.index()][e.colour.index()] = Some(EdgeId(i as u16));
                human_colour_states[e.colour.index()] += 1;
                if !colour_targets[e.colour.index()].contains(&e.to) {
                    colour_targets[e.colour.index()].push(e.to);
                }
            }
        }
        for t in colour_targets.iter_mut() {
            t.sort_unstable();
        }
        let robot: Vec<StateId> = (0..n)
            .map(|s| StateId(s as u16))
            .filter(|&s| task.actor_at(s) == Some(Actor::Robot))
            .collect();
        let mut after_robot = vec![0.0; n];
        for &s in &robot {
            let out = task.outgoing(s);
            for &e in out {
                after_robot[task.edge(e).to.index()] += 1.0 / (out.len() * robot.len()) as f64;
            }
        }
        let best = after_robot.iter().copied().fold(0.0, f64::max);
        let robot_modes: Vec<StateId> = (0..n)
            .filter(|&s| best > 0.0 && after_robot[s] >= best - 1e-12)
            .map(|s| StateId(s as u16))
            .collect();
        let memorise = (0..n)
            .map(|s| prefixes(task, StateId(s as u16), n_mem, max_prefixes))
            .collect();
        let mut value_all_known = vec![0.0; n];
        super::q::cost_to_go(task, config, &|_| 1.0, &mut value_all_known);
        TaskTables {
            human_edge,
            human_colour_states,
            colour_targets,
            robot_states: robot.len(),
            robot_modes,
            robot_mode_p: best,
            memorise,
            value_all_known,
        }
    }
}

/// A choice along a walk: the edge taken at a branch, and the colour (index) of the last
/// press of the edge's actor before it on the walk (none: that actor has not pressed on it).
pub(crate) type Step = (EdgeId, Option<u8>);

/// The first buttons of the paths a human may choose from some state.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Prefix {
    /// The probability of the paths that begin so when each branch is alike.
    pub(crate) p: f64,
    pub(crate) edges: Vec<EdgeId>,
    /// The choices at branches along each walk that begins so.
    pub(crate) walks: Vec<Vec<Step>>,
}

impl Prefix {
    /// Its probability for a human who takes each edge at a branch with `choice[edge]`, or,
    /// where its actor pressed colour `c` before on the walk and `after` is given (nine
    /// times `choice`'s length), with `after[c * edges + edge]`.
    pub(crate) fn chosen(&self, choice: &[f64], after: &[f64]) -> f64 {
        let n = choice.len();
        let after = (after.len() == 9 * n).then_some(after);
        self.walks
            .iter()
            .map(|w| {
                w.iter()
                    .map(|&(e, prev)| match (prev, after) {
                        (Some(c), Some(a)) => a[usize::from(c) * n + e.index()],
                        _ => choice[e.index()],
                    })
                    .product::<f64>()
            })
            .sum()
    }
}

/// The first `n_mem` human edges along every path from `from`, merged when equal, at most
/// `max` of them (the most probable when each branch is alike).
fn prefixes(task: &TaskGraph, from: StateId, n_mem: usize, max: usize) -> Vec<Prefix> {
    let mut done: Vec<Prefix> = Vec::new();
    // Where it is, how probable, the human buttons so far, the choices, and the colour of
    // each actor's last press on the walk (human, robot).
    type Walk = (StateId, f64, Vec<EdgeId>, Vec<Step>, [Option<u8>; 2]);
    let mut stack: Vec<Walk> = vec![(from, 1.0, Vec::new(), Vec::new(), [None; 2])];
    while let Some((s, p, got, walk, last)) = stack.pop() {
        let out = task.outgoing(s);
        if got.len() >= n_mem || out.is_empty() {
            match done.iter_mut().find(|d| d.edges == got) {
                Some(d) => {
                    d.p += p;
                    d.walks.push(walk);
                }
                None => done.push(Prefix {
                    p,
                    edges: got,
                    walks: vec![walk],
                }),
            }
            continue;
        }
        // Bound the exploration for huge tasks: the rest is merged into what we have.
        if stack.len() > 4 * max {
            done.push(Prefix {
                p,
                edges: got,
                walks: vec![walk],
            });
            continue;
        }
        for &e in out.iter().rev() {
            let edge = task.edge(e);
            let by = usize::from(edge.actor == Actor::Robot);
            let mut g = got.clone();
            if edge.actor == Actor::Human {
                g.push(e);
            }
            let mut w = walk.clone();
            if out.len() > 1 {
                w.push((e, last[by]));
            }
            let mut l = last;
            l[by] = Some(edge.colour.index() as u8);
            stack.push((edge.to, p / out.len() as f64, g, w, l));
        }
    }
    done.sort_by(|a, b| b.p.total_cmp(&a.p).then(a.edges.cmp(&b.edges)));
    done.truncate(max.max(1));
    let total: f64 = done.iter().map(|d| d.p).sum();
    for d in done.iter_mut() {
        d.p /= total;
    }
    done
}
