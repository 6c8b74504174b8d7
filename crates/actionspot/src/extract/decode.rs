//! Task decoding: the best ordered, non-overlapping segmentation of a whole observation.
//!
//! When the task's action sequence is known (the order seen in training, e.g. grasp -> pour ->
//! withdraw), the observation is explained as a chain of segments whose actions follow that
//! order, the whole task possibly performed again (transitions i -> i + 1 and last -> first;
//! with `repeat`, also i -> i for actions performed several times in a row), with gaps of
//! unrelated activity anywhere. A segment of action i is worth its combined score minus the
//! action's rejection threshold (the score of "no action" over the same samples), gaps are worth
//! 0, and the chain may start with any action. Dynamic programming over time finds the best chain
//! exactly over the given candidate segments (every window of the pools: PSM proposals, PHMM grid
//! and refinement).
//!
//! Joint decoding (`Decoder::joint`) explains an observation by any sequence of several tasks'
//! chains: within a task an action followed by its next one earns a chain bonus and pays a gap
//! cost per sample between them (in training a chain's actions follow each other directly), any
//! action may be followed by any task's first action at a switch cost, and by any other at a
//! further jump cost.
//!
//! The DP streams (`Decoder`): segments arrive in batches of increasing start, and once every
//! segment ending before sample k is known, positions before k are final. A segment's best
//! predecessor is read from a per-action running maximum indexed by time (with a gap cost, a
//! second one that decays by the cost per sample; for the switch and jump rules, the maximum
//! over every action), so only the running maxima near the current batch and the segments that
//! set one are kept; segments that set no maximum can never be a predecessor and are dropped as
//! soon as their end is processed, and kept ones no maximum in the window leads back to any
//! more are collected from time to time.
//!
//! Complexity: O(T * A + N * (1 + S)) time for T samples, A actions, N candidate segments and
//! at most S chained predecessors per action (O(N * A) for one task); memory O(batch) for
//! pending segments and the window of running maxima, plus the live kept segments. For
//! T = 100,000 samples, 3 actions and a few hundred thousand candidates that is well under a
//! second.

/// A candidate segment of action `action` (index in task order), inclusive bounds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Segment {
    /// Index of the action in task order (the grammar's order).
    pub action: usize,
    /// First sample.
    pub start: usize,
    /// Last sample (inclusive).
    pub end: usize,
    /// Combined score minus the action's threshold.
    pub value: f64,
}

/// What may follow what.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Grammar {
    /// An action may follow itself (performed several times in a row).
    pub repeat: bool,
    /// Value subtracted when the task starts again after its last action (a second
    /// instance must be worth more than this to be reported).
    pub restart_cost: f64,
    /// Joint decoding only: any other transition (entering a task after its first action,
    /// skipping or going back within one) at `restart_cost + jump_cost`; infinite: never. A
    /// chain whose first action was missed still reports the rest.
    pub jump_cost: f64,
    /// Joint decoding only: value added for each free in-task transition (an action followed
    /// by its task's next action), so a chain of actions performed in order is worth more than
    /// its segments alone: context the per-window verifier does not see.
    pub chain_bonus: f64,
    /// Joint decoding only: value subtracted per sample of gap between an action and the
    /// next action of its chain (0: gaps are free). In training a chain's actions follow
    /// each other directly, so a grasp seconds before its task's next action is less likely
    /// the same performance; a transition it makes too costly falls back to the switch or
    /// jump rule.
    pub gap_cost: f64,
}

impl Default for Grammar {
    fn default() -> Self {
        Grammar {
            repeat: false,
            restart_cost: 0.0,
            jump_cost: f64::INFINITY,
            chain_bonus: 0.0,
            gap_cost: 0.0,
        }
    }
}

/// Can action `to` follow action `from` in a task of `n` actions, and at what cost?
fn follows(from: usize, to: usize, n: usize, g: &Grammar) -> Option<f64> {
    if from + 1 == n && to == 0 {
        Some(g.restart_cost)
    } else if to == from + 1 || (g.repeat && to == from) {
        Some(0.0)
    } else {
        None
    }
}

const NONE: u32 = u32::MAX;

/// How many chained transitions' bonus `Decoder::guess` credits a chain in progress with (each
/// only where the chain can continue that far): 1.5, the chain continued by its next action
/// and half the bonus of the one after. Chosen on `bench --live` among 1, 1.5 and 2 by a rule
/// fixed before the run: guess p95 4.8 s -> 3.8 s with fewer false guesses than 1
/// (docs/live.md "Measured").
pub const GUESS_CREDIT: f64 = 1.5;

/// Kept segments below this many are never collected (`Decoder::collect`).
const COLLECT_AT_LEAST: usize = 1 << 14;

/// A segment that set a running maximum, with its payload and its chain's predecessor.
#[derive(Clone)]
struct Kept<P> {
    segment: Segment,
    payload: P,
    prev: u32,
    /// Segments in its chain, itself included (`settled` meets chains by depth).
    depth: u32,
}

/// Joint decoding: how chains may reach an action.
#[derive(Clone)]
struct Rule {
    /// The actions it may follow as the next of their chain: free, with the chain bonus, paying
    /// the gap cost.
    chained_from: Vec<usize>,
    /// It starts its task: any action may precede it at the switch cost (others at the switch
    /// plus jump cost). Either cost is the same for every predecessor, so it reads the best
    /// chain of any action.
    first: bool,
}

impl Rule {
    /// What entering this action other than by a chained transition costs: the switch cost
    /// for a task's first action, plus the jump cost for any other (infinite: never).
    fn entry_cost(&self, g: &Grammar) -> f64 {
        if self.first {
            g.restart_cost
        } else {
            g.restart_cost + g.jump_cost
        }
    }
}

/// The streaming DP. Push segments (any order among those not yet final), `advance` to a
/// position once every segment ending before it has been pushed, `finish` at the end.
/// Cloned by a stream to try windows for its guess without changing its own decoder.
#[derive(Clone)]
pub struct Decoder<P> {
    n: usize,
    /// Joint decoding: per action, how it may follow the others; None for one task (`follows`).
    rules: Option<Vec<Rule>>,
    t: usize,
    grammar: Grammar,
    /// Rows of `n`, one per position from `base`: `best[(k - base) * n + a]`, the best chain
    /// value whose last segment is action `a` and ends at or before `k`, with the kept segment
    /// achieving it.
    base: usize,
    best: Vec<(f64, u32)>,
    /// Joint decoding with a gap cost, rows as `best`: the best over chains whose last segment
    /// is action `a`, ending at e <= k, of their value minus `gap_cost * (k - e)`: what a
    /// chained successor starting at k + 1 reads. Empty without a gap cost (`best`).
    chain: Vec<(f64, u32)>,
    /// Joint decoding: `any[k - base]`, the best of `best` over every action at k.
    any: Vec<(f64, u32)>,
    /// Positions below `done` are final.
    done: usize,
    /// Segments not yet final, in push order.
    pending: Vec<(Segment, P)>,
    /// `advance`'s buffer: (end, index into `pending`) of the segments it makes final.
    ready: Vec<(usize, u32)>,
    kept: Vec<Kept<P>>,
    /// Kept segments after the last collection, and the fewest ever collected.
    live: usize,
    collect_at: usize,
    /// Joint decoding: per action, an upper bound on any segment's value (`bound_segments`;
    /// empty: none known).
    upper: Vec<f64>,
    /// Joint decoding: an upper bound on the value of a chain that starts at a non-first
    /// action and continues only by chained transitions (`fresh_prefix`); +inf: none known.
    prefix_bound: f64,
    /// Joint decoding: the most a chain can still gain after its last segment, per kind of
    /// running maximum (`reach`); +inf: none known.
    reach: Reach,
    /// The latest start pushed since construction or `reset`: segments pushed later start at
    /// or after it (`push`'s contract for a stream), so they read no position before it, less
    /// one (`settled`).
    last_start: usize,
    /// Chained transitions' bonus the guess credits a chain in progress with (`guess`).
    guess_credit: f64,
}

impl<P: Copy> Decoder<P> {
    /// A decoder for an observation of `t` samples and a task of `n_actions` actions.
    pub fn new(t: usize, n_actions: usize, grammar: Grammar) -> Self {
        Decoder {
            n: n_actions,
            rules: None,
            t,
            grammar,
            base: 0,
            best: Vec::new(),
            chain: Vec::new(),
            any: Vec::new(),
            done: 0,
            pending: Vec::new(),
            ready: Vec::new(),
            kept: Vec::new(),
            live: 0,
            collect_at: COLLECT_AT_LEAST,
            upper: Vec::new(),
            prefix_bound: f64::INFINITY,
            reach: Reach::unknown(n_actions),
            last_start: 0,
            guess_credit: GUESS_CREDIT,
        }
    }

    /// `guess` credits a chain in progress with the bonus of up to `credit` more chained
    /// transitions (`GUESS_CREDIT` unless set; finite, at least 0, else ignored). The final
    /// answer does not read it.
    pub fn set_guess_credit(&mut self, credit: f64) {
        if credit.is_finite() && credit >= 0.0 {
            self.guess_credit = credit;
        }
    }

    /// Joint decoding: every segment of action `a` pushed from now on is worth at most
    /// `upper[a]` (a proven bound, e.g. `openworld::margin_bound`). It lets `settled` decide
    /// before the end where a chain starting afresh at a non-first action would otherwise
    /// keep the empty chain live (docs/live.md "When a detection is final").
    pub fn bound_segments(&mut self, upper: Vec<f64>) {
        assert_eq!(upper.len(), self.n, "one bound per action");
        self.upper = upper;
        self.prefix_bound = self.fresh_prefix();
        self.reach = self.reach();
    }

    /// Joint decoding of several tasks (`task_sizes[i]` actions each, numbered task after
    /// task): within a task its order as for one task; any action may be followed by the first
    /// action of any task, at `grammar.restart_cost` (a task switch or restart), and any action
    /// by any other at `restart_cost + jump_cost`, so the observation is any sequence of any
    /// task's action chains with gaps of background.
    pub fn joint(t: usize, task_sizes: &[usize], grammar: Grammar) -> Self {
        let repeat = grammar.repeat;
        Self::joint_by(t, task_sizes, grammar, |from, to| {
            to == from + 1 || (repeat && to == from)
        })
    }

    /// Joint decoding where, within a task, the actions that may follow each other freely are
    /// the learned ones (`successors[a][b]`, actions numbered as in `joint`; an action may
    /// follow itself if so marked) instead of the fixed order: a task like KIT's left hand
    /// (approach, hold, retreat, approach, lift, ...) has no single order. Everything else as
    /// `joint`. Entries across tasks are ignored.
    pub fn joint_learned(
        t: usize,
        task_sizes: &[usize],
        grammar: Grammar,
        successors: Vec<Vec<bool>>,
    ) -> Self {
        Self::joint_by(t, task_sizes, grammar, |from, to| successors[from][to])
    }

    /// Joint decoding where `free(from, to)` says which in-task transitions are chained (a
    /// task's restart falls through to the switch rule).
    fn joint_by(
        t: usize,
        task_sizes: &[usize],
        grammar: Grammar,
        free: impl Fn(usize, usize) -> bool,
    ) -> Self {
        let mut d = Self::new(t, task_sizes.iter().sum(), grammar);
        // The first action of each action's task.
        let mut first = Vec::new();
        for &n in task_sizes {
            first.extend(std::iter::repeat_n(first.len(), n));
        }
        let rules = (0..d.n)
            .map(|to| Rule {
                chained_from: (0..d.n)
                    .filter(|&from| first[from] == first[to] && free(from, to))
                    .collect(),
                first: first[to] == to,
            })
            .collect();
        d.rules = Some(rules);
        d
    }

    /// Start again on a new observation of `t` samples with the costs of `grammar` (which
    /// transitions are free stays as constructed), keeping the memory already allocated: a
    /// grid of grammars over one observation then allocates it once.
    pub fn reset(&mut self, t: usize, grammar: Grammar) {
        self.t = t;
        self.grammar = grammar;
        (self.base, self.done, self.live) = (0, 0, 0);
        self.best.clear();
        self.chain.clear();
        self.any.clear();
        self.pending.clear();
        self.ready.clear();
        self.kept.clear();
        self.last_start = 0;
        self.prefix_bound = self.fresh_prefix();
        self.reach = self.reach();
    }

    /// Chained transitions pay for their gap (joint decoding with a gap cost).
    fn decays(&self) -> bool {
        self.rules.is_some() && self.grammar.gap_cost > 0.0
    }

    /// Add a candidate. Segments outside the observation, of an unknown action, or ending at a
    /// position already final (a caller's ordering error) are ignored (and flagged in debug).
    /// A stream's contract, which `settled` and `earliest_after` rely on: a segment pushed
    /// after a call of either starts at or after every segment pushed before that call.
    pub fn push(&mut self, segment: Segment, payload: P) {
        let valid = segment.start <= segment.end && segment.end < self.t && segment.action < self.n;
        debug_assert!(
            segment.end >= self.done,
            "segment pushed after its end was final"
        );
        debug_assert!(
            segment.start == 0 || segment.start > self.base,
            "segment starts before the kept window of running maxima"
        );
        // A segment over its bound (a caller's error) ends the early decisions the bound
        // allowed: from then on only the rules that need no bound decide.
        if valid
            && !self.upper.is_empty()
            && (segment.value > self.upper[segment.action] || segment.value.is_nan())
        {
            self.upper.clear();
            self.prefix_bound = f64::INFINITY;
            self.reach = Reach::unknown(self.n);
        }
        if valid && segment.end >= self.done {
            self.last_start = self.last_start.max(segment.start);
            self.pending.push((segment, payload));
        }
    }

    fn at(&self, a: usize, k: usize) -> (f64, u32) {
        if k < self.base {
            // Dropped by `forget_before`: callers promise not to look there.
            return (f64::NEG_INFINITY, NONE);
        }
        self.best[(k - self.base) * self.n + a]
    }

    /// What a chained successor starting at k + 1 reads (`chain`, or `best` without a gap
    /// cost).
    fn chained_at(&self, a: usize, k: usize) -> (f64, u32) {
        if !self.decays() {
            return self.at(a, k);
        }
        if k < self.base {
            return (f64::NEG_INFINITY, NONE);
        }
        self.chain[(k - self.base) * self.n + a]
    }

    fn any_at(&self, k: usize) -> (f64, u32) {
        if k < self.base {
            return (f64::NEG_INFINITY, NONE);
        }
        self.any[k - self.base]
    }

    /// The best chain a segment can continue, as (value with the transition's cost, kept
    /// segment), over every rule that lets it follow; (-inf, NONE) for none.
    fn predecessor(&self, s: &Segment) -> (f64, u32) {
        let mut best = (f64::NEG_INFINITY, NONE);
        let mut offer = |(b, arg): (f64, u32), cost: f64| {
            if b - cost > best.0 {
                best = (b - cost, arg);
            }
        };
        if s.start == 0 {
            return best;
        }
        let j = s.start - 1;
        match &self.rules {
            None => {
                for from in 0..self.n {
                    if let Some(cost) = follows(from, s.action, self.n, &self.grammar) {
                        offer(self.at(from, j), cost);
                    }
                }
            }
            Some(rules) => {
                let rule = &rules[s.action];
                let g = &self.grammar;
                let cost = rule.entry_cost(g);
                // An infinite switch cost offers -inf, which is never taken.
                if cost.is_finite() {
                    offer(self.any_at(j), cost);
                }
                for &from in &rule.chained_from {
                    offer(self.chained_at(from, j), -self.grammar.chain_bonus);
                }
            }
        }
        best
    }

    /// Make every position below `upto` final (all segments ending there have been pushed).
    pub fn advance(&mut self, upto: usize) {
        let upto = upto.min(self.t);
        if self.done >= upto {
            return;
        }
        // The segments ending before `upto`, by end (push order among equal ends), as
        // indices: sorting the segments themselves would move their payloads.
        let mut ready = std::mem::take(&mut self.ready);
        ready.clear();
        ready.extend(
            self.pending
                .iter()
                .enumerate()
                .filter(|(_, (s, _))| s.end < upto)
                .map(|(i, (s, _))| (s.end, i as u32)),
        );
        ready.sort_unstable();
        let pending = std::mem::take(&mut self.pending);
        self.run(
            upto,
            ready.len(),
            |j| pending[ready[j].1 as usize].0,
            |j| pending[ready[j].1 as usize].1,
        );
        self.pending = pending;
        self.ready = ready;
        self.pending.retain(|(s, _)| s.end >= upto);
    }

    /// The DP over positions `done..upto`: `segment(j)` for j < `count` are the segments
    /// ending there, sorted by end (push order among equal ends), none ending before `done`;
    /// `payload(j)` is read only for the few that set a running maximum.
    fn run(
        &mut self,
        upto: usize,
        count: usize,
        segment: impl Fn(usize) -> Segment,
        payload: impl Fn(usize) -> P,
    ) {
        let (n, decays) = (self.n, self.decays());
        let mut next = 0;
        let mut winner: Vec<Option<(f64, u32, usize)>> = vec![None; n];
        while self.done < upto {
            let k = self.done;
            let row = (k - self.base) * n;
            if k > self.base {
                self.best.extend_from_within(row - n..row);
                if decays {
                    // The previous row, every value less the cost per sample (copied, then
                    // decayed in place: no per-entry capacity check, so it vectorises).
                    let gap = self.grammar.gap_cost;
                    self.chain.extend_from_within(row - n..row);
                    self.chain[row..].iter_mut().for_each(|e| e.0 -= gap);
                }
            } else {
                self.best.resize(row + n, (f64::NEG_INFINITY, NONE));
                if decays {
                    self.chain.resize(row + n, (f64::NEG_INFINITY, NONE));
                }
            }
            // The best new chain per action ending exactly here (first wins ties): start a new
            // chain here, or continue the best compatible chain before it.
            winner.fill(None);
            let first = next;
            while next < count && segment(next).end == k {
                let i = next;
                let s = segment(i);
                let (b, p) = self.predecessor(&s);
                let (v, p) = if b > f64::NEG_INFINITY && b + s.value > s.value {
                    (b + s.value, p)
                } else {
                    (s.value, NONE)
                };
                if winner[s.action].is_none_or(|(w, _, _)| v > w) {
                    winner[s.action] = Some((v, p, i));
                }
                next += 1;
            }
            // The best of the row over every action (first wins ties), kept up to date as
            // entries rise: a rising entry only takes it over by beating it, or by equalling
            // it from an earlier action.
            let (mut any, mut any_action) = match k.checked_sub(self.base + 1) {
                Some(prev) if self.rules.is_some() => {
                    let b = self.any[prev];
                    let a = if b.1 == NONE {
                        n
                    } else {
                        self.kept[b.1 as usize].segment.action
                    };
                    (b, a)
                }
                _ => ((f64::NEG_INFINITY, NONE), n),
            };
            if next > first {
                for (a, w) in winner.iter().enumerate() {
                    let Some((v, prev, i)) = *w else { continue };
                    let sets_best = v > self.best[row + a].0;
                    let sets_chain = decays && v > self.chain[row + a].0;
                    if sets_best || sets_chain {
                        let (segment, payload) = (segment(i), payload(i));
                        let depth = if prev == NONE {
                            1
                        } else {
                            self.kept[prev as usize].depth + 1
                        };
                        self.kept.push(Kept {
                            segment,
                            payload,
                            prev,
                            depth,
                        });
                        let id = (self.kept.len() - 1) as u32;
                        if sets_best {
                            self.best[row + a] = (v, id);
                            if v > any.0 || (v == any.0 && a < any_action) {
                                (any, any_action) = ((v, id), a);
                            }
                        }
                        if sets_chain {
                            self.chain[row + a] = (v, id);
                        }
                    }
                }
            }
            if self.rules.is_some() {
                debug_assert_eq!(any, {
                    let mut any = (f64::NEG_INFINITY, NONE);
                    for &b in &self.best[row..row + n] {
                        if b.0 > any.0 {
                            any = b;
                        }
                    }
                    any
                });
                self.any.push(any);
            }
            self.done += 1;
        }
    }

    /// Drop the running maxima that no segment can read any more: the caller promises that no
    /// segment pushed from now on starts before `k`; pending ones may start earlier. Kept
    /// segments no running maximum leads to any more are collected from time to time, so
    /// memory follows the window, not the observation.
    pub fn forget_before(&mut self, k: usize) {
        let first_start = self
            .pending
            .iter()
            .map(|(s, _)| s.start)
            .fold(k, usize::min);
        let keep_from = first_start
            .saturating_sub(1)
            .min(self.done.saturating_sub(1));
        if keep_from > self.base {
            let cut = keep_from - self.base;
            self.best.drain(..cut * self.n);
            if self.decays() {
                self.chain.drain(..cut * self.n);
            }
            if self.rules.is_some() {
                self.any.drain(..cut);
            }
            self.base = keep_from;
        }
        if self.kept.len() >= 2 * self.live.max(self.collect_at) {
            self.collect();
        }
    }

    /// Drop the kept segments that no running maximum in the window leads back to (their
    /// chains can never be reported), renumbering the rest in order.
    fn collect(&mut self) {
        let mut alive = vec![false; self.kept.len()];
        let roots = self.best.iter().chain(&self.chain).chain(&self.any);
        for &(_, root) in roots {
            let mut i = root;
            while i != NONE && !alive[i as usize] {
                alive[i as usize] = true;
                i = self.kept[i as usize].prev;
            }
        }
        let mut renumber = vec![NONE; self.kept.len()];
        let mut next = 0u32;
        for (i, &a) in alive.iter().enumerate() {
            if a {
                renumber[i] = next;
                next += 1;
            }
        }
        let map = |i: u32| {
            if i == NONE {
                NONE
            } else {
                renumber[i as usize]
            }
        };
        let mut i = 0;
        self.kept.retain(|_| {
            i += 1;
            alive[i - 1]
        });
        // A predecessor was kept before its successor, so order and links survive.
        for k in &mut self.kept {
            k.prev = map(k.prev);
        }
        let rows = self.best.iter_mut().chain(&mut self.chain);
        rows.chain(&mut self.any).for_each(|a| a.1 = map(a.1));
        self.live = self.kept.len();
    }

    /// The earliest start of a segment the final chain can hold after its first `depth`
    /// (pending, or kept deeper than `depth` in its chain; None: none held). Segments pushed
    /// later start later than every one pushed before (`push`'s contract for a stream).
    pub fn earliest_after(&self, depth: usize) -> Option<usize> {
        let kept = self.kept.iter().filter(|k| k.depth as usize > depth);
        let kept = kept.map(|k| k.segment.start);
        self.pending.iter().map(|(s, _)| s.start).chain(kept).min()
    }

    /// Segments held: pushed and not yet final, or kept as part of a chain.
    pub fn pending(&self) -> usize {
        self.pending.len() + self.kept.len()
    }

    /// The number of actions.
    pub fn actions(&self) -> usize {
        self.n
    }

    /// The observation ends at `t` samples (at least the positions already final): a
    /// stream's decoder is made before it knows its length.
    pub fn set_len(&mut self, t: usize) {
        self.t = t.max(self.done);
    }

    /// Partial traceback: the start of the best chain that no segment pushed later can change,
    /// as a speech recogniser emits the words every live hypothesis shares. A live hypothesis
    /// is a chain a later segment or the final answer can still read: every running maximum
    /// from the earliest position a pending or later segment reads on, whose value exceeds
    /// the lowest cost of a transition (`floor`: a chain worth less is never continued nor
    /// reported), and the empty chain, while some action could still start a chain of its own
    /// (`fresh_possible`). Their shared start, the chain up to their deepest common segment,
    /// is in the final answer whatever comes, and it only grows.
    pub fn settled(&self) -> Vec<(Segment, P)> {
        self.settled_by(true)
    }

    /// `settled`; without `dominance`, every running maximum above the floor is live (the
    /// rule before dominance, for the tests to compare).
    fn settled_by(&self, dominance: bool) -> Vec<(Segment, P)> {
        if self.done == 0 || self.kept.is_empty() {
            return Vec::new();
        }
        let first = self
            .pending
            .iter()
            .map(|(s, _)| s.start)
            .fold(self.done, usize::min);
        // Predecessors are read at `start - 1`; a segment at 0 always starts its own chain.
        if first == 0 || self.fresh_possible(first - 1) {
            return Vec::new();
        }
        let from = (first - 1).max(self.base) - self.base;
        let floor = self.floor();
        let n = self.n;
        // Dominance: a chain in the final answer is, up to its first later transition by the
        // switch or jump rule of joint decoding (or to the end), the best chain at that
        // position, which is at or after `done - 1`, so worth at least the best chain there
        // now (running maxima never decrease). A running maximum that cannot reach that value
        // with what may follow it (`reach`; unbounded in task decoding) is no live hypothesis.
        // The level is lowered by more than the DP's summation can round, so a tie stays live.
        let level = if dominance {
            let top = (0..n)
                .map(|a| self.at(a, self.done - 1).0)
                .fold(f64::NEG_INFINITY, f64::max);
            top - 1e-9 * (1.0 + top.abs())
        } else {
            f64::NEG_INFINITY
        };
        let live = |v: f64, gain: f64| v > floor && (v >= level || v + gain >= level);
        // Positions before `ahead` are read by no segment pushed later, only by those
        // pending that start right after them: there what may follow is a pending segment at
        // its own value (`next`). The last final position stands for every later one.
        let last = self.done - 1 - self.base;
        let ahead = (self.last_start.saturating_sub(1).max(self.base) - self.base)
            .min(last)
            .max(from);
        let next = self.next_gains(from, ahead);
        let rows = |r: usize| -> Option<usize> { (r < ahead).then(|| r - from) };
        // With a gap cost chained successors read `chain`, so a `best` entry matters only as
        // the best chain (then `any` holds it too) or as the whole answer.
        let columns = |rows_of: &[(f64, u32)], chained: bool| -> Vec<u32> {
            let gain = |i: usize| {
                let (r, a) = (from + i / n, i % n);
                match (chained, rows(r)) {
                    (false, _) => f64::NEG_INFINITY,
                    (true, Some(k)) => next.chained[k * n + a],
                    (true, None) => self.reach.after[a],
                }
            };
            rows_of
                .iter()
                .enumerate()
                .filter(|&(i, &(v, id))| id != NONE && live(v, gain(i)))
                .map(|(_, &(_, id))| id)
                .collect()
        };
        let decays = self.decays();
        let mut roots = columns(&self.best[from * n..], !decays);
        if decays {
            roots.extend(columns(&self.chain[from * n..], true));
        }
        if self.rules.is_some() {
            let gain = |i: usize| match rows(from + i) {
                Some(k) => next.switched[k],
                None => self.reach.switched,
            };
            let any = self.any[from..].iter().enumerate();
            let any = any.filter(|&(i, &(v, id))| id != NONE && live(v, gain(i)));
            roots.extend(any.map(|(_, &(_, id))| id));
        }
        roots.sort_unstable();
        roots.dedup();
        let Some((&head, rest)) = roots.split_first() else {
            return Vec::new();
        };
        let mut common = head;
        for &r in rest {
            common = self.meet(common, r);
            if common == NONE {
                return Vec::new();
            }
        }
        self.trace(common)
    }

    /// The chain as decoded so far: the best over the positions already final, as if the
    /// observation ended there (a stream's provisional answer).
    pub fn so_far(&self) -> Vec<(Segment, P)> {
        let mut end = NONE;
        let mut total = 0.0;
        if self.done > 0 {
            for a in 0..self.n {
                let (b, arg) = self.at(a, self.done - 1);
                if b > total {
                    total = b;
                    end = arg;
                }
            }
        }
        self.trace(end)
    }

    /// A stream's guess: the chain decoded so far (`so_far`), then the chain in progress.
    /// A joint chain opened by a switch pays the switch cost at its first segment and earns
    /// it back by the chain bonus of its next transitions, so "the observation ends here"
    /// drops a chain's first segments until their successors are in. The guess credits each
    /// chain with the bonus of `guess_credit` more chained transitions, as far as its last
    /// action's chained successors go (the chain in progress continued by its next actions
    /// at a margin of zero or more, right away) and appends, after `so_far`'s last segment,
    /// the segments of the best chain so credited that start after it. Nothing changes for
    /// one task's decoding (no chain bonus).
    pub fn guess(&self) -> Vec<(Segment, P)> {
        let mut chain = self.so_far();
        let bonus = self.grammar.chain_bonus;
        let Some(rules) = self.rules.as_ref().filter(|_| bonus > 0.0 && self.done > 0) else {
            return chain;
        };
        // Per action, the most chained transitions that can follow it, up to the credit's
        // (and, for a cycle, the actions') number.
        let rounds = (self.guess_credit.ceil() as usize).min(self.n);
        let mut further = vec![0usize; self.n];
        for _ in 0..rounds {
            let mut next = further.clone();
            for (to, r) in rules.iter().enumerate() {
                for &from in &r.chained_from {
                    next[from] = next[from].max(further[to] + 1);
                }
            }
            further = next;
        }
        let (mut end, mut total) = (NONE, 0.0);
        for (a, &k) in further.iter().enumerate() {
            let (b, arg) = self.at(a, self.done - 1);
            let credited = b + bonus * self.guess_credit.min(k as f64);
            if credited > total {
                (total, end) = (credited, arg);
            }
        }
        let after = chain.last().map(|(s, _)| s.end);
        chain.extend(
            self.trace(end)
                .into_iter()
                .filter(|(s, _)| after.is_none_or(|e| s.start > e)),
        );
        chain
    }

    /// The chain ending at kept segment `end`, in time order.
    fn trace(&self, mut end: u32) -> Vec<(Segment, P)> {
        let mut chain = Vec::new();
        while end != NONE {
            let k = &self.kept[end as usize];
            chain.push((k.segment, k.payload));
            end = k.prev;
        }
        chain.reverse();
        chain
    }

    /// The deepest kept segment on both chains (NONE: none).
    fn meet(&self, mut a: u32, mut b: u32) -> u32 {
        let depth = |i: u32| self.kept[i as usize].depth;
        let up = |i: u32| self.kept[i as usize].prev;
        while a != NONE && b != NONE && depth(a) > depth(b) {
            a = up(a);
        }
        while a != NONE && b != NONE && depth(b) > depth(a) {
            b = up(b);
        }
        while a != b && a != NONE && b != NONE {
            (a, b) = (up(a), up(b));
        }
        if a == b {
            a
        } else {
            NONE
        }
    }

    /// The lowest cost any transition subtracts (a bonus is a negative cost): a chain worth
    /// no more than this never beats starting afresh, nor the empty answer.
    fn floor(&self) -> f64 {
        let g = &self.grammar;
        let mut floor = 0.0f64.min(g.restart_cost);
        if self.rules.is_some() {
            floor = floor.min(g.restart_cost + g.jump_cost).min(-g.chain_bonus);
        }
        floor
    }

    /// Whether a segment starting after position `j` might start a chain of the final
    /// answer of its own (its best predecessor worth nothing): then the empty chain is a live
    /// hypothesis. Bounded from below by the running maxima that never decrease (chains
    /// paying a gap cost do). In joint decoding a chain starting afresh at a non-first action
    /// is also ruled out once the best chain so far (`any` at j) is worth more than such a
    /// chain's start can be (`prefix_bound`): its first transition that is not chained reads
    /// the best chain at its position, at least `any` at j and so not the chain's own start,
    /// and a chain with no such transition is worth less than the best chain so far.
    fn fresh_possible(&self, j: usize) -> bool {
        if j < self.base {
            return true;
        }
        (0..self.n).any(|to| {
            let mut bound = f64::NEG_INFINITY;
            match &self.rules {
                None => {
                    for from in 0..self.n {
                        if let Some(cost) = follows(from, to, self.n, &self.grammar) {
                            bound = bound.max(self.at(from, j).0 - cost);
                        }
                    }
                }
                Some(rules) => {
                    let (rule, g) = (&rules[to], &self.grammar);
                    let any = self.any_at(j).0;
                    if !rule.first && self.prefix_bound < any {
                        return false;
                    }
                    if rule.first {
                        bound = bound.max(any - g.restart_cost);
                    } else if (g.restart_cost + g.jump_cost).is_finite() {
                        bound = bound.max(any - g.restart_cost - g.jump_cost);
                    }
                    if !self.decays() {
                        for &from in &rule.chained_from {
                            bound = bound.max(self.at(from, j).0 + g.chain_bonus);
                        }
                    }
                }
            }
            bound.is_nan() || bound <= 0.0
        })
    }

    /// The best chain (segments with their payloads, in time order) and its total value.
    pub fn finish(mut self) -> (Vec<(Segment, P)>, f64) {
        self.best_chain()
    }

    /// `finish`, keeping the decoder for `reset`.
    pub fn best_chain(&mut self) -> (Vec<(Segment, P)>, f64) {
        self.advance(self.t);
        let mut end = NONE;
        let mut total = 0.0;
        if self.t > 0 {
            for a in 0..self.n {
                let (b, arg) = self.at(a, self.t - 1);
                if b > total {
                    total = b;
                    end = arg;
                }
            }
        }
        let mut chain = Vec::new();
        while end != NONE {
            let k = &self.kept[end as usize];
            chain.push((k.segment, k.payload));
            end = k.prev;
        }
        chain.reverse();
        (chain, total)
    }
}

impl<P: Copy> Decoder<P> {
    /// `best_chain` of this decoder `reset` to `grammar` and fed `sorted`'s segments: the
    /// same chain and value, bit for bit (tested), without the streaming's per-batch
    /// filtering and sorting. A grid of grammars over one observation sorts its segments once
    /// and decodes each grammar this way.
    pub fn decode_sorted(
        &mut self,
        grammar: Grammar,
        sorted: &Sorted<P>,
    ) -> (Vec<(Segment, P)>, f64) {
        self.decode_sorted_by(grammar, sorted, FORGET_EVERY)
    }

    /// `decode_sorted`, dropping the running maxima no later segment reads every `every`
    /// positions (`forget_before`, as a stream does): the rows then stay a window of the
    /// longest segment, in cache, instead of T x A of them written out to memory per decoding.
    fn decode_sorted_by(
        &mut self,
        grammar: Grammar,
        sorted: &Sorted<P>,
        every: usize,
    ) -> (Vec<(Segment, P)>, f64) {
        assert_eq!(sorted.n, self.n, "segments sorted for another decoder");
        self.reset(sorted.t, grammar);
        let (segs, payloads) = (&sorted.segments, &sorted.payloads);
        let (mut from, mut upto) = (0, 0);
        while upto < sorted.t {
            upto = upto.saturating_add(every.max(1)).min(sorted.t);
            let to = from + segs[from..].partition_point(|s| s.end < upto);
            let first = from;
            self.run(
                upto,
                to - first,
                |j| segs[first + j],
                |j| payloads[first + j],
            );
            from = to;
            // Nothing pending: the segments left start at `first_start[from]` or later.
            self.forget_before(sorted.first_start[from]);
        }
        self.best_chain()
    }
}

/// Positions `Decoder::decode_sorted` makes final between two `forget_before`s.
const FORGET_EVERY: usize = 1 << 12;

/// Segments of one observation sorted by end once, push order kept among equal ends (what
/// `Decoder::advance` sorts on every call), for `Decoder::decode_sorted`. Segments and
/// payloads are held apart: every decoding reads every segment, few payloads.
#[derive(Clone, Debug)]
pub struct Sorted<P> {
    t: usize,
    n: usize,
    segments: Vec<Segment>,
    payloads: Vec<P>,
    /// `first_start[i]`: the earliest start among `segments[i..]` (`t` past the last).
    first_start: Vec<usize>,
}

impl<P: Copy> Sorted<P> {
    /// `pushed`, in the order a decoder of `n` actions over `t` samples would be pushed them;
    /// the segments `Decoder::push` ignores are left out.
    pub fn new(t: usize, n: usize, pushed: impl IntoIterator<Item = (Segment, P)>) -> Self {
        let mut all: Vec<(Segment, P)> = pushed
            .into_iter()
            .filter(|(s, _)| s.start <= s.end && s.end < t && s.action < n)
            .collect();
        // Stable: push order among equal ends.
        all.sort_by_key(|(s, _)| s.end);
        let (segments, payloads): (Vec<Segment>, Vec<P>) = all.into_iter().unzip();
        let mut first_start = vec![t; segments.len() + 1];
        for (i, s) in segments.iter().enumerate().rev() {
            first_start[i] = s.start.min(first_start[i + 1]);
        }
        Sorted {
            t,
            n,
            segments,
            payloads,
            first_start,
        }
    }
}

/// The best chain (indices into `segments`, in time order) and its total value, all segments
/// at once. `t` is the observation length, `n_actions` the task's action count.
pub fn decode(
    segments: &[Segment],
    t: usize,
    n_actions: usize,
    grammar: &Grammar,
) -> (Vec<usize>, f64) {
    let mut d = Decoder::new(t, n_actions, *grammar);
    for (i, s) in segments.iter().enumerate() {
        d.push(*s, i);
    }
    let (chain, total) = d.finish();
    (chain.into_iter().map(|(_, i)| i).collect(), total)
}

mod bounds;
use bounds::Reach;

#[cfg(test)]
mod tests;
