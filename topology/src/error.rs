//! The crate's one error type: every fallible operation of `topology` returns it.

use thiserror::Error;

/// Everything that can go wrong in the analysis. Variants name the offending input
/// so that a command-line user sees what to fix.
#[derive(Debug, Error, Clone, PartialEq)]
#[non_exhaustive]
pub enum Error {
    /// Occurs when an edge joins a node to itself.
    #[error("edge [{0}, {0}] is a self-loop")]
    SelfLoop(usize),
    /// Occurs when the same undirected edge is listed twice.
    #[error("edge [{0}, {1}] is listed twice")]
    DuplicateEdge(usize, usize),
    /// Occurs when an edge names a node id that is not below `n`.
    #[error("edge [{i}, {j}] names a node id >= n = {n}")]
    NodeOutOfRange {
        /// First endpoint as given.
        i: usize,
        /// Second endpoint as given.
        j: usize,
        /// The graph's node count.
        n: usize,
    },
    /// Occurs when a graph has no nodes (or too few for the operation).
    #[error("graph has {n} nodes; {what} needs at least {min}")]
    TooFewNodes {
        /// Node count.
        n: usize,
        /// Minimum required.
        min: usize,
        /// The operation asking.
        what: &'static str,
    },
    /// Occurs when the graph is not connected, so λ2 = 0 and no eigenratio exists.
    #[error("graph is disconnected: λ2 = 0 (node {unreached} cannot be reached from node 0)")]
    Disconnected {
        /// A node not reachable from node 0.
        unreached: usize,
    },
    /// Occurs when a d-regular graph on n nodes cannot exist or is not asked sensibly.
    #[error("no {d}-regular graph on {n} nodes: {why}")]
    InvalidRegular {
        /// Requested node count.
        n: usize,
        /// Requested degree.
        d: usize,
        /// The violated condition.
        why: &'static str,
    },
    /// Occurs when the random d-regular generator was stuck on every allowed try.
    #[error("random {d}-regular graph on {n} nodes: no success in {tries} tries")]
    GenerationFailed {
        /// Node count.
        n: usize,
        /// Degree.
        d: usize,
        /// Tries made.
        tries: usize,
    },
    /// Occurs when parameters of a named graph family are out of range.
    #[error("invalid {family} parameters: {why}")]
    InvalidFamily {
        /// Family name.
        family: &'static str,
        /// The violated condition.
        why: String,
    },
    /// Occurs when a grounded set names a node twice, a node >= n, or every node.
    #[error("invalid grounded set: {0}")]
    InvalidGroundSet(String),
    /// Occurs when the exact Cheeger constant is asked of a graph too large to enumerate.
    #[error("exact Cheeger constant enumerates 2^n subsets; n = {n} exceeds the limit {max}")]
    CheegerTooLarge {
        /// Node count.
        n: usize,
        /// The limit.
        max: usize,
    },
    /// Occurs when a matrix text cannot be parsed.
    #[error("cannot parse {name}: {why}")]
    MatrixParse {
        /// Which matrix ("A", "B", "K").
        name: String,
        /// What is wrong.
        why: String,
    },
    /// Occurs when matrix shapes do not fit together (A square, B n×1, K 1×n).
    #[error("dimension mismatch: {0}")]
    Dimension(String),
    /// Occurs when a matrix or number holds NaN or infinity.
    #[error("{0} contains NaN or infinity")]
    NotFinite(String),
    /// Occurs when (A, B) is not controllable, so Assumption 1 fails.
    #[error("(A, B) is not controllable (controllability matrix rank {rank} < n = {n})")]
    NotControllable {
        /// Numerical rank found.
        rank: usize,
        /// State dimension.
        n: usize,
    },
    /// Occurs when no consensus gain can exist: M(A) ≥ δ of the interval (Assumption 1).
    #[error("no stabilising gain exists for {what}: M(A) = {m:.6} >= δ = {delta}")]
    NotConsensusable {
        /// What the gain was for ("leaderless network", "grounded network {6}", ...).
        what: String,
        /// M(A), the product of the unstable eigenvalues' moduli.
        m: f64,
        /// δ of the interval's ratio, formatted (may be "inf").
        delta: String,
    },
    /// Occurs when a requested ζ lies outside [(1−ρ)/(1+ρ), 1/M(A)).
    #[error("ζ = {zeta} is outside the admissible interval [{lo:.6}, {hi:.6}{close}")]
    ZetaOutOfRange {
        /// Requested ζ.
        zeta: f64,
        /// Lower end (1−ρ)/(1+ρ).
        lo: f64,
        /// Upper end 1/M(A).
        hi: f64,
        /// "]" when the upper end is admissible (A Schur), ")" otherwise.
        close: &'static str,
    },
    /// Occurs when the Riccati iteration produced no P whose MARI residual is positive definite.
    #[error(
        "MARI (eq. 6) found no certificate P after {iterations} iterations at ζ = {zeta:.6} (1/M(A) = {inv_m:.6}); try a smaller ζ"
    )]
    MariFailed {
        /// Iterations run.
        iterations: usize,
        /// ζ used.
        zeta: f64,
        /// 1/M(A).
        inv_m: f64,
    },
    /// Occurs when no ζ of the admissible range certifies a gain: the search
    /// from the midpoint outwards ([`crate::synthesis::ZETA_SEARCH`]) found none.
    #[error(
        "no ζ certifies a gain for {what}: {tried} tried from the midpoint of [{lo:.6}, {hi:.6}) outwards; the last: {last}"
    )]
    NoZetaCertifies {
        /// What the gain was for.
        what: String,
        /// How many ζ were tried.
        tried: usize,
        /// The range's lower end (1−ρ)/(1+ρ).
        lo: f64,
        /// Its upper end 1/M(A).
        hi: f64,
        /// Why the last one failed.
        last: String,
    },
    /// Occurs when a designed gain fails its own verification (should not happen; reported, not hidden).
    #[error("designed K does not stabilise λ = {lambda}: ρ(A − λBK) = {rho}")]
    VerificationFailed {
        /// Failing Laplacian eigenvalue.
        lambda: f64,
        /// Its closed-loop spectral radius.
        rho: f64,
    },
    /// Occurs when an iterative eigensolver did not converge in its iteration budget.
    #[error(
        "Lanczos did not converge for {what} in {iterations} iterations (residual {residual:e})"
    )]
    NoConvergence {
        /// Which eigenvalue.
        what: &'static str,
        /// Iterations run.
        iterations: usize,
        /// Last residual bound.
        residual: f64,
    },
    /// Occurs when a parameter of a computation is out of its range (e.g. a sweep with no seeds).
    #[error("invalid argument: {0}")]
    InvalidArgument(String),
    /// Occurs when an exact search evaluated every grounded spectrum its budget
    /// allowed before it could prove its answer (the message says what it found).
    #[error("{0}")]
    BudgetExceeded(String),
    /// Occurs when a graph would have more nodes than [`crate::graph::MAX_NODES`]:
    /// refused before anything is allocated for it.
    #[error("a graph of {n} nodes is larger than this tool takes ({max})")]
    TooManyNodes {
        /// Nodes asked for.
        n: usize,
        /// The largest graph.
        max: usize,
    },
    /// Occurs when a graph file is not valid JSON of the expected shape.
    #[error("graph file: {0}")]
    GraphFormat(String),
}

impl Error {
    /// Whether this is a valid question with no answer (no stabilising gain, no
    /// certificate, a solver or generator that gave up) rather than bad input:
    /// the command line exits 1 for these and 2 for the rest, and the Python
    /// package raises `NoAnswer` for these and `ValueError` for the rest.
    pub fn is_no_answer(&self) -> bool {
        matches!(
            self,
            Error::NotConsensusable { .. }
                | Error::MariFailed { .. }
                | Error::NoZetaCertifies { .. }
                | Error::VerificationFailed { .. }
                | Error::NoConvergence { .. }
                | Error::GenerationFailed { .. }
                | Error::BudgetExceeded(_)
        )
    }
}

/// The value called `name` in a table of names (a method, say); an unknown name
/// is an error naming `what` and listing the names known.
pub(crate) fn by_name<T: Copy>(what: &str, names: &[(&'static str, T)], name: &str) -> Result<T> {
    names
        .iter()
        .find(|(n, _)| *n == name)
        .map(|&(_, v)| v)
        .ok_or_else(|| {
            let known: Vec<&str> = names.iter().map(|(n, _)| *n).collect();
            Error::InvalidArgument(format!(
                "{what} {name:?}: expected one of {}",
                known.join(", ")
            ))
        })
}

/// Shorthand for results of this crate.
pub type Result<T> = std::result::Result<T, Error>;
