//! The task of the experiment (paper III.B, Fig. 3): a directed acyclic graph of states from a
//! start state to a goal state, whose every edge is one button of one actor with a colour, and
//! the two 3x3 boards that map colours to buttons.
//!
//! A [`TaskGraph`] can only be built through [`TaskGraph::new`], which validates a plain
//! [`TaskSpec`]; every other part of the core may therefore rely on its invariants (acyclic,
//! every state on a path from start to goal, one actor per state, distinct colours per state,
//! both boards a permutation of the nine colours).

use std::fmt;

/// One of the nine button colours. Both boards carry every colour exactly once.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Colour {
    Red,
    Orange,
    Yellow,
    Green,
    LightBlue,
    DarkBlue,
    Purple,
    Rose,
    Brown,
}

impl Colour {
    /// All colours, in their canonical order (the order of the 9 colour actions).
    pub const ALL: [Colour; 9] = [
        Colour::Red,
        Colour::Orange,
        Colour::Yellow,
        Colour::Green,
        Colour::LightBlue,
        Colour::DarkBlue,
        Colour::Purple,
        Colour::Rose,
        Colour::Brown,
    ];

    /// Position in [`Colour::ALL`].
    pub fn index(self) -> usize {
        self as usize
    }

    /// The colour at position `i` of [`Colour::ALL`].
    pub fn from_index(i: usize) -> Option<Colour> {
        Colour::ALL.get(i).copied()
    }

    /// The stable snake_case name used in logs, configs and messages.
    pub fn name(self) -> &'static str {
        match self {
            Colour::Red => "red",
            Colour::Orange => "orange",
            Colour::Yellow => "yellow",
            Colour::Green => "green",
            Colour::LightBlue => "light_blue",
            Colour::DarkBlue => "dark_blue",
            Colour::Purple => "purple",
            Colour::Rose => "rose",
            Colour::Brown => "brown",
        }
    }

    /// Parses a name produced by [`Colour::name`].
    pub fn from_name(name: &str) -> Option<Colour> {
        Colour::ALL.into_iter().find(|c| c.name() == name)
    }

    /// An X11 colour name that Graphviz understands.
    fn graphviz(self) -> &'static str {
        match self {
            Colour::Red => "red",
            Colour::Orange => "orange",
            Colour::Yellow => "gold",
            Colour::Green => "forestgreen",
            Colour::LightBlue => "lightskyblue",
            Colour::DarkBlue => "navy",
            Colour::Purple => "purple",
            Colour::Rose => "hotpink",
            Colour::Brown => "saddlebrown",
        }
    }
}

impl fmt::Display for Colour {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// Who presses a button.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Actor {
    Robot,
    Human,
}

impl Actor {
    pub fn name(self) -> &'static str {
        match self {
            Actor::Robot => "robot",
            Actor::Human => "human",
        }
    }
}

impl fmt::Display for Actor {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A state (node) of the task graph.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct StateId(pub u16);

impl StateId {
    pub fn index(self) -> usize {
        usize::from(self.0)
    }
}

impl fmt::Display for StateId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.0)
    }
}

/// An edge (transition) of the task graph, by its position in [`TaskGraph::edges`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct EdgeId(pub u16);

impl EdgeId {
    pub fn index(self) -> usize {
        usize::from(self.0)
    }
}

impl fmt::Display for EdgeId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.0)
    }
}

/// One transition: `actor` presses the button of `colour` in state `from`, which leads to `to`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Edge {
    pub from: StateId,
    pub to: StateId,
    pub actor: Actor,
    pub colour: Colour,
}

/// A 3x3 board: `buttons[row * 3 + col]` is the colour of that button.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct BoardLayout {
    pub buttons: [Colour; 9],
}

impl BoardLayout {
    /// The board with the colours in canonical order.
    pub const CANONICAL: BoardLayout = BoardLayout {
        buttons: Colour::ALL,
    };

    /// (row, column) of the button of `colour`; every valid board has every colour.
    pub fn position(&self, colour: Colour) -> (usize, usize) {
        let i = self
            .buttons
            .iter()
            .position(|&c| c == colour)
            .unwrap_or(colour.index());
        (i / 3, i % 3)
    }

    /// The colours of the buttons next to `colour`'s (up, down, left, right; corners have
    /// two, edges three, the middle four): the first `n` of the array.
    pub fn neighbours(&self, colour: Colour) -> ([Colour; 4], usize) {
        let (r, c) = self.position(colour);
        let mut out = [colour; 4];
        let mut n = 0;
        for (dr, dc) in [(-1i32, 0i32), (1, 0), (0, -1), (0, 1)] {
            let (rr, cc) = (r as i32 + dr, c as i32 + dc);
            if (0..3).contains(&rr) && (0..3).contains(&cc) {
                out[n] = self.buttons[(rr * 3 + cc) as usize];
                n += 1;
            }
        }
        (out, n)
    }

    fn check(&self, board: Actor) -> Result<(), TaskError> {
        // A missing colour says more than the duplicate that must then exist.
        if let Some(colour) = Colour::ALL.into_iter().find(|c| !self.buttons.contains(c)) {
            return Err(TaskError::BoardMissingColour { board, colour });
        }
        for first in 0..9 {
            if let Some(second) = (first + 1..9).find(|&j| self.buttons[j] == self.buttons[first]) {
                return Err(TaskError::BoardDuplicateColour {
                    board,
                    colour: self.buttons[first],
                    first,
                    second,
                });
            }
        }
        Ok(())
    }
}

/// A task as plain data (from a file, a message or the generator), not yet validated.
#[derive(Debug, Clone, PartialEq)]
pub struct TaskSpec {
    pub n_states: usize,
    pub start: StateId,
    pub goal: StateId,
    pub edges: Vec<Edge>,
    pub human_board: BoardLayout,
    pub robot_board: BoardLayout,
}

/// Why a [`TaskSpec`] is not a valid task; every variant names where the problem is.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TaskError {
    #[error("the task has {n_states} states; it needs at least 2 (a start and a goal)")]
    TooFewStates { n_states: usize },
    #[error("the task has {n_states} states; at most {max} are supported")]
    TooManyStates { n_states: usize, max: usize },
    #[error("the task has {n_edges} edges; at most {max} are supported")]
    TooManyEdges { n_edges: usize, max: usize },
    #[error("{which} state {state} does not exist (the task has states 0..{n_states})")]
    EndpointOutOfRange {
        which: &'static str,
        state: StateId,
        n_states: usize,
    },
    #[error("start and goal are the same state {0}")]
    StartIsGoal(StateId),
    #[error(
        "edge {edge} ({from} -> {to}) names state {to}, which does not exist (the task has states 0..{n_states})"
    )]
    EdgeOutOfRange {
        edge: EdgeId,
        from: StateId,
        to: StateId,
        n_states: usize,
    },
    #[error("edge {edge} loops on state {state}")]
    SelfLoop { edge: EdgeId, state: StateId },
    #[error("the task has a cycle through states {}", join(.states))]
    Cycle { states: Vec<StateId> },
    #[error("the goal {goal} has an outgoing edge {edge}")]
    GoalHasEdge { goal: StateId, edge: EdgeId },
    #[error("the goal {goal} is not reachable from the start {start}")]
    UnreachableGoal { goal: StateId, start: StateId },
    #[error("state {state} is not reachable from the start {start}")]
    Unreachable { state: StateId, start: StateId },
    #[error("state {state} has no path to the goal {goal}")]
    DeadEnd { state: StateId, goal: StateId },
    #[error("state {state} has two outgoing edges of colour {colour}: edges {first} and {second}")]
    DuplicateColour {
        state: StateId,
        colour: Colour,
        first: EdgeId,
        second: EdgeId,
    },
    #[error(
        "state {state} has edges of both actors (edge {robot_edge} is the robot's, edge {human_edge} the human's); each state belongs to one actor"
    )]
    MixedActors {
        state: StateId,
        robot_edge: EdgeId,
        human_edge: EdgeId,
    },
    #[error("the {board} board has no button of colour {colour}")]
    BoardMissingColour { board: Actor, colour: Colour },
    #[error("the {board} board has colour {colour} twice, at buttons {first} and {second}")]
    BoardDuplicateColour {
        board: Actor,
        colour: Colour,
        first: usize,
        second: usize,
    },
}

fn join(states: &[StateId]) -> String {
    let names: Vec<String> = states.iter().map(|s| s.to_string()).collect();
    names.join(" -> ")
}

/// The largest task the message types and the generator support.
pub const MAX_STATES: usize = 1024;
/// The largest number of edges a task may have.
pub const MAX_EDGES: usize = 4096;

/// A validated task graph. See the module documentation for its invariants.
#[derive(Debug, Clone, PartialEq)]
pub struct TaskGraph {
    spec: TaskSpec,
    /// Outgoing edges per state, in edge order.
    out: Vec<Vec<EdgeId>>,
    /// Incoming edges per state, in edge order.
    incoming: Vec<Vec<EdgeId>>,
    /// States in a topological order (start first).
    topo: Vec<StateId>,
}

impl TaskGraph {
    /// Validates `spec` into a task graph.
    pub fn new(spec: TaskSpec) -> Result<TaskGraph, TaskError> {
        let n = spec.n_states;
        if n < 2 {
            return Err(TaskError::TooFewStates { n_states: n });
        }
        if n > MAX_STATES {
            return Err(TaskError::TooManyStates {
                n_states: n,
                max: MAX_STATES,
            });
        }
        if spec.edges.len() > MAX_EDGES {
            return Err(TaskError::TooManyEdges {
                n_edges: spec.edges.len(),
                max: MAX_EDGES,
            });
        }
        for (which, state) in [("start", spec.start), ("goal", spec.goal)] {
            if state.index() >= n {
                return Err(TaskError::EndpointOutOfRange {
                    which,
                    state,
                    n_states: n,
                });
            }
        }
        if spec.start == spec.goal {
            return Err(TaskError::StartIsGoal(spec.start));
        }
        let mut out = vec![Vec::new(); n];
        let mut incoming = vec![Vec::new(); n];
        for (i, e) in spec.edges.iter().enumerate() {
            let id = EdgeId(i as u16);
            for s in [e.from, e.to] {
                if s.index() >= n {
                    return Err(TaskError::EdgeOutOfRange {
                        edge: id,
                        from: e.from,
                        to: s,
                        n_states: n,
                    });
                }
            }
            if e.from == e.to {
                return Err(TaskError::SelfLoop {
                    edge: id,
                    state: e.from,
                });
            }
            if e.from == spec.goal {
                return Err(TaskError::GoalHasEdge {
                    goal: spec.goal,
                    edge: id,
                });
            }
            out[e.from.index()].push(id);
            incoming[e.to.index()].push(id);
        }
        for (s, edges) in out.iter().enumerate() {
            let state = StateId(s as u16);
            for (a, &ea) in edges.iter().enumerate() {
                for &eb in &edges[a + 1..] {
                    let (x, y) = (spec.edges[ea.index()], spec.edges[eb.index()]);
                    if x.colour == y.colour {
                        return Err(TaskError::DuplicateColour {
                            state,
                            colour: x.colour,
                            first: ea,
                            second: eb,
                        });
                    }
                    if x.actor != y.actor {
                        let (robot_edge, human_edge) = if x.actor == Actor::Robot {
                            (ea, eb)
                        } else {
                            (eb, ea)
                        };
                        return Err(TaskError::MixedActors {
                            state,
                            robot_edge,
                            human_edge,
                        });
                    }
                }
            }
        }
        let topo = topological_order(&spec, &out)?;
        // Every state lies on a path from start to goal.
        let from_start = reach(n, spec.start, |s| {
            out[s.index()].iter().map(|e| spec.edges[e.index()].to)
        });
        if !from_start[spec.goal.index()] {
            return Err(TaskError::UnreachableGoal {
                goal: spec.goal,
                start: spec.start,
            });
        }
        if let Some(s) = (0..n).find(|&s| !from_start[s]) {
            return Err(TaskError::Unreachable {
                state: StateId(s as u16),
                start: spec.start,
            });
        }
        let to_goal = reach(n, spec.goal, |s| {
            incoming[s.index()]
                .iter()
                .map(|e| spec.edges[e.index()].from)
        });
        if let Some(s) = (0..n).find(|&s| !to_goal[s]) {
            return Err(TaskError::DeadEnd {
                state: StateId(s as u16),
                goal: spec.goal,
            });
        }
        spec.human_board.check(Actor::Human)?;
        spec.robot_board.check(Actor::Robot)?;
        Ok(TaskGraph {
            spec,
            out,
            incoming,
            topo,
        })
    }

    /// The smallest task: one human press of red from the start (state 0) to the goal, both
    /// boards canonical. A stand-in where any valid task will do, and the latency benchmark's
    /// episode (every other colour is a mistake, so it never ends).
    pub fn single_press() -> TaskGraph {
        let spec = TaskSpec {
            n_states: 2,
            start: StateId(0),
            goal: StateId(1),
            edges: vec![Edge {
                from: StateId(0),
                to: StateId(1),
                actor: Actor::Human,
                colour: Colour::Red,
            }],
            human_board: BoardLayout::CANONICAL,
            robot_board: BoardLayout::CANONICAL,
        };
        match TaskGraph::new(spec) {
            Ok(t) => t,
            Err(_) => unreachable!("the single-press task is valid"),
        }
    }

    /// The paper's Fig. 3 in spirit, small: the robot branches at the start (yellow -> 1,
    /// red -> 2), the human presses purple (1) or light blue (2) into 3 — a state with two
    /// incoming edges — and the robot green into the goal 4. For tests and examples.
    pub fn diamond() -> TaskGraph {
        let edge = |from, to, actor, colour| Edge {
            from: StateId(from),
            to: StateId(to),
            actor,
            colour,
        };
        let spec = TaskSpec {
            n_states: 5,
            start: StateId(0),
            goal: StateId(4),
            edges: vec![
                edge(0, 1, Actor::Robot, Colour::Yellow),
                edge(0, 2, Actor::Robot, Colour::Red),
                edge(1, 3, Actor::Human, Colour::Purple),
                edge(2, 3, Actor::Human, Colour::LightBlue),
                edge(3, 4, Actor::Robot, Colour::Green),
            ],
            human_board: BoardLayout::CANONICAL,
            robot_board: BoardLayout::CANONICAL,
        };
        match TaskGraph::new(spec) {
            Ok(t) => t,
            Err(_) => unreachable!("the diamond task is valid"),
        }
    }

    pub fn spec(&self) -> &TaskSpec {
        &self.spec
    }
    pub fn n_states(&self) -> usize {
        self.spec.n_states
    }
    pub fn start(&self) -> StateId {
        self.spec.start
    }
    pub fn goal(&self) -> StateId {
        self.spec.goal
    }
    pub fn edges(&self) -> &[Edge] {
        &self.spec.edges
    }
    pub fn edge(&self, id: EdgeId) -> &Edge {
        &self.spec.edges[id.index()]
    }
    pub fn human_board(&self) -> &BoardLayout {
        &self.spec.human_board
    }
    pub fn robot_board(&self) -> &BoardLayout {
        &self.spec.robot_board
    }
    pub fn board(&self, actor: Actor) -> &BoardLayout {
        match actor {
            Actor::Human => &self.spec.human_board,
            Actor::Robot => &self.spec.robot_board,
        }
    }
    /// The outgoing edges of `state`, in edge order.
    pub fn outgoing(&self, state: StateId) -> &[EdgeId] {
        &self.out[state.index()]
    }
    /// The incoming edges of `state`, in edge order.
    pub fn incoming(&self, state: StateId) -> &[EdgeId] {
        &self.incoming[state.index()]
    }
    /// The fewest own (human) presses from each state to the goal (`usize::MAX` where the
    /// goal cannot be reached, which a valid task never has).
    pub fn own_presses(&self) -> Vec<usize> {
        let mut presses = vec![usize::MAX; self.n_states()];
        presses[self.goal().index()] = 0;
        for &s in self.topological_order().iter().rev() {
            for &e in self.outgoing(s) {
                let edge = self.edge(e);
                let rest = presses[edge.to.index()];
                if rest != usize::MAX {
                    let own = usize::from(edge.actor == Actor::Human);
                    presses[s.index()] = presses[s.index()].min(rest + own);
                }
            }
        }
        presses
    }

    /// States in a topological order, start first and goal last.
    pub fn topological_order(&self) -> &[StateId] {
        &self.topo
    }
    /// The actor whose turn it is in `state` (`None` for the goal).
    pub fn actor_at(&self, state: StateId) -> Option<Actor> {
        self.out[state.index()].first().map(|&e| self.edge(e).actor)
    }
    /// The edge of `state` whose button has `colour`, if there is one.
    pub fn edge_with_colour(&self, state: StateId, colour: Colour) -> Option<EdgeId> {
        self.out[state.index()]
            .iter()
            .copied()
            .find(|&e| self.edge(e).colour == colour)
    }
    /// Whether `actor` pressing `colour` in `state` is a transition (else it is a mistake).
    pub fn transition(&self, state: StateId, actor: Actor, colour: Colour) -> Option<EdgeId> {
        self.edge_with_colour(state, colour)
            .filter(|&e| self.edge(e).actor == actor)
    }

    /// The shortest and longest number of edges on a path from `from` to the goal.
    pub fn path_length_range(&self, from: StateId) -> (usize, usize) {
        let n = self.n_states();
        let mut shortest = vec![usize::MAX; n];
        let mut longest = vec![0usize; n];
        shortest[self.goal().index()] = 0;
        for &s in self.topo.iter().rev() {
            for &e in self.outgoing(s) {
                let to = self.edge(e).to.index();
                if shortest[to] != usize::MAX {
                    shortest[s.index()] = shortest[s.index()].min(shortest[to] + 1);
                    longest[s.index()] = longest[s.index()].max(longest[to] + 1);
                }
            }
        }
        (shortest[from.index()], longest[from.index()])
    }

    /// States with more than one outgoing edge of `actor` (where that actor chooses the path).
    pub fn branch_states(&self, actor: Actor) -> impl Iterator<Item = StateId> + '_ {
        (0..self.n_states())
            .map(|s| StateId(s as u16))
            .filter(move |&s| self.out[s.index()].len() > 1 && self.actor_at(s) == Some(actor))
    }

    /// States where paths join (more than one incoming edge).
    pub fn merge_states(&self) -> impl Iterator<Item = StateId> + '_ {
        (0..self.n_states())
            .map(|s| StateId(s as u16))
            .filter(move |&s| self.incoming[s.index()].len() > 1)
    }

    /// The task as Graphviz DOT, drawn as the paper's Fig. 3: states as nodes from left to
    /// right, each edge in its button's colour, ending in a square for a robot press and a
    /// circle for a human press.
    pub fn to_dot(&self, title: &str) -> String {
        let mut dot = String::new();
        dot.push_str(&format!(
            "digraph \"{}\" {{\n  rankdir=LR;\n  node [shape=circle, fontname=\"Helvetica\"];\n  edge [penwidth=2.5, fontname=\"Helvetica\", fontsize=10];\n",
            title.replace('"', "'")
        ));
        for s in 0..self.n_states() {
            let state = StateId(s as u16);
            let style = if state == self.start() {
                ", style=bold, xlabel=\"start\""
            } else if state == self.goal() {
                ", shape=doublecircle, xlabel=\"goal\""
            } else {
                ""
            };
            dot.push_str(&format!("  s{s} [label=\"{s}\"{style}];\n"));
        }
        for (i, e) in self.edges().iter().enumerate() {
            let head = match e.actor {
                Actor::Robot => "box",
                Actor::Human => "dot",
            };
            dot.push_str(&format!(
                "  s{} -> s{} [color={c}, arrowhead={head}, label=\"{actor} {colour}\", tooltip=\"edge {i}\"];\n",
                e.from,
                e.to,
                c = e.colour.graphviz(),
                actor = e.actor,
                colour = e.colour,
            ));
        }
        dot.push_str("}\n");
        dot
    }
}

fn topological_order(spec: &TaskSpec, out: &[Vec<EdgeId>]) -> Result<Vec<StateId>, TaskError> {
    // Depth-first search with colours; a grey successor closes a cycle.
    #[derive(Clone, Copy, PartialEq)]
    enum Mark {
        White,
        Grey,
        Black,
    }
    let n = spec.n_states;
    let mut mark = vec![Mark::White; n];
    let mut order = Vec::with_capacity(n);
    let mut parent = vec![usize::MAX; n];
    // Visit the start first so that it comes first in the order.
    let roots = std::iter::once(spec.start.index()).chain(0..n);
    for root in roots {
        if mark[root] != Mark::White {
            continue;
        }
        let mut stack = vec![(root, 0usize)];
        mark[root] = Mark::Grey;
        while let Some(&mut (s, ref mut next)) = stack.last_mut() {
            if let Some(&e) = out[s].get(*next) {
                *next += 1;
                let to = spec.edges[e.index()].to.index();
                match mark[to] {
                    Mark::White => {
                        mark[to] = Mark::Grey;
                        parent[to] = s;
                        stack.push((to, 0));
                    }
                    Mark::Grey => {
                        // The back edge s -> to closes the walk to -> .. -> s -> to.
                        let mut walk = vec![StateId(s as u16)];
                        let mut at = s;
                        while at != to && parent[at] != usize::MAX {
                            at = parent[at];
                            walk.push(StateId(at as u16));
                        }
                        walk.reverse();
                        return Err(TaskError::Cycle {
                            states: normalise_cycle(walk),
                        });
                    }
                    Mark::Black => {}
                }
            } else {
                mark[s] = Mark::Black;
                order.push(StateId(s as u16));
                stack.pop();
            }
        }
    }
    order.reverse();
    Ok(order)
}

/// A cycle as a closed walk starting at its smallest state: `[a, b, c, a]`.
fn normalise_cycle(walk: Vec<StateId>) -> Vec<StateId> {
    let mut ring: Vec<StateId> = walk;
    if ring.len() > 1 && ring.first() == ring.last() {
        ring.pop();
    }
    if ring.is_empty() {
        return ring;
    }
    let min = (0..ring.len()).min_by_key(|&i| ring[i]).unwrap_or(0);
    ring.rotate_left(min);
    ring.push(ring[0]);
    ring
}

fn reach<I: Iterator<Item = StateId>>(
    n: usize,
    from: StateId,
    next: impl Fn(StateId) -> I,
) -> Vec<bool> {
    let mut seen = vec![false; n];
    let mut stack = vec![from];
    seen[from.index()] = true;
    while let Some(s) = stack.pop() {
        for t in next(s) {
            if !seen[t.index()] {
                seen[t.index()] = true;
                stack.push(t);
            }
        }
    }
    seen
}

/// Tasks for the tests of the whole crate.
#[cfg(test)]
pub(crate) mod fixtures {
    use super::*;

    /// The paper's Fig. 3 in spirit: the robot branches at the start (yellow -> 1, red -> 2),
    /// the human presses purple (1) or light blue (2) into 3, the robot green into the goal 4.
    pub(crate) fn diamond() -> TaskGraph {
        TaskGraph::diamond()
    }

    /// A task of `n` states (start 0, goal `n − 1`, the canonical boards) with these edges
    /// (from, to, whose, colour); panics if it is not a valid task.
    pub(crate) fn task(edges: &[(u16, u16, Actor, Colour)], n: usize) -> TaskGraph {
        TaskGraph::new(TaskSpec {
            n_states: n,
            start: StateId(0),
            goal: StateId(n as u16 - 1),
            edges: edges
                .iter()
                .map(|&(from, to, actor, colour)| Edge {
                    from: StateId(from),
                    to: StateId(to),
                    actor,
                    colour,
                })
                .collect(),
            human_board: BoardLayout::CANONICAL,
            robot_board: BoardLayout::CANONICAL,
        })
        .unwrap()
    }

    /// Five human presses in a row: red, orange, yellow, green, light blue.
    pub(crate) fn five_presses() -> TaskGraph {
        let c = [
            Colour::Red,
            Colour::Orange,
            Colour::Yellow,
            Colour::Green,
            Colour::LightBlue,
        ];
        let edges: Vec<_> = (0..5)
            .map(|i| (i, i + 1, Actor::Human, c[i as usize]))
            .collect();
        task(&edges, 6)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn edge(from: u16, to: u16, actor: Actor, colour: Colour) -> Edge {
        Edge {
            from: StateId(from),
            to: StateId(to),
            actor,
            colour,
        }
    }

    /// The paper's Fig. 3 in spirit: the robot branches at the start, the paths merge.
    pub(crate) fn diamond() -> TaskSpec {
        TaskGraph::diamond().spec().clone()
    }

    #[test]
    fn a_valid_task_is_accepted_and_answers_questions() {
        let task = TaskGraph::new(diamond()).unwrap();
        assert_eq!(task.actor_at(StateId(0)), Some(Actor::Robot));
        assert_eq!(task.actor_at(StateId(4)), None);
        assert_eq!(
            task.transition(StateId(1), Actor::Human, Colour::Purple),
            Some(EdgeId(2))
        );
        assert_eq!(task.transition(StateId(1), Actor::Human, Colour::Red), None);
        assert_eq!(
            task.transition(StateId(1), Actor::Robot, Colour::Purple),
            None
        );
        assert_eq!(
            task.branch_states(Actor::Robot).collect::<Vec<_>>(),
            [StateId(0)]
        );
        assert_eq!(task.merge_states().collect::<Vec<_>>(), [StateId(3)]);
        assert_eq!(task.path_length_range(StateId(0)), (3, 3));
        assert_eq!(task.topological_order()[0], StateId(0));
        assert_eq!(*task.topological_order().last().unwrap(), StateId(4));
    }

    #[test]
    fn each_kind_of_bad_task_is_rejected_with_where() {
        type Break = Box<dyn Fn(&mut TaskSpec)>;
        let cases: Vec<(Break, &str)> = vec![
            (
                Box::new(|t| t.edges.push(edge(3, 1, Actor::Robot, Colour::Brown))),
                "cycle through states 1 -> 3 -> 1",
            ),
            (
                Box::new(|t| t.edges[4] = edge(3, 3, Actor::Robot, Colour::Green)),
                "edge 4 loops on state 3",
            ),
            (
                Box::new(|t| t.edges[1].colour = Colour::Yellow),
                "state 0 has two outgoing edges of colour yellow: edges 0 and 1",
            ),
            (
                Box::new(|t| t.edges[1].actor = Actor::Human),
                "state 0 has edges of both actors",
            ),
            (
                Box::new(|t| t.human_board.buttons[8] = Colour::Red),
                "the human board has no button of colour brown",
            ),
            (
                Box::new(|t| t.edges[2].to = StateId(9)),
                "edge 2 (1 -> 9) names state 9",
            ),
            (
                Box::new(|t| {
                    t.edges.pop();
                }),
                "the goal 4 is not reachable from the start 0",
            ),
            (
                Box::new(|t| {
                    t.n_states = 6;
                    t.edges.push(edge(0, 5, Actor::Robot, Colour::Brown));
                }),
                "state 5 has no path to the goal 4",
            ),
            (
                Box::new(|t| {
                    t.edges.remove(1);
                }),
                "state 2 is not reachable from the start 0",
            ),
            (
                Box::new(|t| t.goal = StateId(0)),
                "start and goal are the same state 0",
            ),
        ];
        for (break_it, expected) in cases {
            let mut spec = diamond();
            break_it(&mut spec);
            let err = TaskGraph::new(spec).unwrap_err().to_string();
            assert!(
                err.contains(expected),
                "{err:?} should contain {expected:?}"
            );
        }
    }

    #[test]
    fn dot_draws_robot_edges_as_squares_and_human_edges_as_circles() {
        let dot = TaskGraph::new(diamond()).unwrap().to_dot("fig3");
        assert!(dot.starts_with("digraph \"fig3\""));
        assert!(dot.contains("s0 -> s1 [color=gold, arrowhead=box"));
        assert!(dot.contains("s1 -> s3 [color=purple, arrowhead=dot"));
        assert_eq!(dot.matches("->").count(), 5);
    }

    #[test]
    fn colour_names_round_trip() {
        for c in Colour::ALL {
            assert_eq!(Colour::from_name(c.name()), Some(c));
            assert_eq!(Colour::from_index(c.index()), Some(c));
        }
        assert_eq!(Colour::from_name("white"), None);
    }
}
