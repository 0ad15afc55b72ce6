//! The sizes the runtime's tables are capped at, each in one place. Tables over hidden
//! variables hold one entry per assignment, so their size doubles with every variable.

/// Hidden variables tabulated jointly at most: the variables one action's outcomes depend
/// on (checked when a graph is read), the touched variables of a `Knowledge` table and of
/// the belief filter's joint table. 2^20 entries is about a million; beyond that the
/// filter and the planners would spend their time and memory on one table.
///
/// The compiler caps the variables that bear on one part's freedom lower (16, its
/// `MAX_VARS_PER_PART`), which keeps every compiled graph under this limit.
pub const MAX_TABLE_VARS: usize = 20;

/// Hidden variables a flat model may have: flat states are (graph state, full assignment),
/// 2^n per graph state, and a flat belief is a vector over them (the `.pomdp` export, PBVI
/// and the executor of its policies).
pub const MAX_FLAT_VARS: usize = 20;

/// Flat states at most (graph states times 2^hidden): the `.pomdp` format has no factored
/// states, and point-based solvers store vectors of this length.
pub const MAX_FLAT_STATES: usize = 500_000;

/// (action, state) pairs a point-based solver tabulates at most: SARSOP and PBVI keep
/// expected rewards and bound vectors per pair (8 bytes each, a few tables), so this caps
/// them near a gigabyte whatever a `.pomdp` file declares within its own limits.
pub const MAX_SOLVER_PAIRS: usize = 20_000_000;

/// Hidden variables at most for the planners that play out every full assignment (the
/// deterministic baseline and Q-learning's exact evaluation): 2^18 episodes per evaluation.
pub const MAX_ENUMERATED_VARS: usize = 18;

/// Direct-state (start) readings at most: planners solve one problem per combination of
/// readings, 2^16 at most.
pub const MAX_READINGS: usize = 16;

/// Steps a plan may take per part of the product before it gives up ([`step_limit`]).
pub const STEPS_PER_PART: usize = 4;

/// Steps a plan may take on top of [`STEPS_PER_PART`] per part ([`step_limit`]).
pub const EXTRA_STEPS: usize = 16;

/// Plans that run longer than this many steps on a product of `parts` parts give up (a
/// policy that loops would otherwise never end); also the length of a training episode.
pub const fn step_limit(parts: usize) -> usize {
    STEPS_PER_PART * parts + EXTRA_STEPS
}

/// The exact planner on tools that fail at random: a variable that failed attempts taught
/// about is taken as settled once its less likely value has a posterior below this. The
/// mass so moved is what the planner's error bound counts (docs/planners.md).
pub const CERTAIN_BELOW: f64 = 1e-12;

/// ... and, whatever its posterior, once the search is this many beliefs deep (a tool that
/// almost never works on a free part teaches little per attempt), so the recursion stays
/// bounded; the mass moved counts in the error bound as well.
pub const MAX_CHANCE_DEPTH: usize = 200;

/// Bytes an input file (graph, policy, journal, `.pomdp`) may have: it is read whole, so
/// anything larger, or endless (`/dev/zero`), is refused before it exhausts memory.
pub const MAX_INPUT_BYTES: u64 = 256 << 20;

/// Magnitude a reward, time or penalty may have: a year of seconds is 3e7, so anything
/// beyond is a corrupt file, and sums of such numbers would lose all precision.
pub const MAX_MAGNITUDE: f64 = 1e12;

/// States, actions or observations a `.pomdp` file may declare: its tables are dense per
/// (action, state), so the declared sizes are checked before anything is allocated.
pub const MAX_POMDP_STATES: usize = MAX_FLAT_STATES;
pub const MAX_POMDP_ACTIONS: usize = 10_000;
pub const MAX_POMDP_OBSERVATIONS: usize = 10_000;
/// Entries of the (actions x states) tables of a `.pomdp` file, and of its dense
/// observation table (actions x states x observations).
pub const MAX_POMDP_ENTRIES: usize = 50_000_000;
