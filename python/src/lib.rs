//! `grounding_swarm._native`: the PyO3 layer over `topology`. Glue only: Python
//! values in, and out the library's answer as the JSON text `topology … --json`
//! prints (the Python side `json.loads` it, so a dict equals the command line's
//! to the last bit). Errors carry the library's message: `ValueError` for bad
//! input, `NoAnswerError` for a valid question with no answer (the command
//! line's exit 1), with the JSON of what was computed when there is some. Every
//! computation runs with the GIL released.

use pyo3::create_exception;
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use topology::analysis::{self, AnalyzeOptions};
use topology::answer::{self, DesignAnswer, DesignFor};
use topology::countermeasure::{DEFAULT_MAX_ADDED, Selection};
use topology::generate::{self, RegularMethod};
use topology::select::{DEFAULT_EXACT_BUDGET, DEFAULT_RANDOM_SEED, Strategy};
use topology::{Dynamics, Error, Graph, GroundSet, Method, linalg};

create_exception!(
    _native,
    NoAnswerError,
    PyRuntimeError,
    "A valid question with no answer; args are (message, JSON text of what was computed, or None)."
);

/// The library's error as the Python exception its kind calls for.
fn raise(e: Error) -> PyErr {
    if e.is_no_answer() {
        NoAnswerError::new_err((e.to_string(), None::<String>))
    } else {
        PyValueError::new_err(e.to_string())
    }
}

fn to_json<T: serde::Serialize>(v: &T) -> PyResult<String> {
    serde_json::to_string(v).map_err(|e| PyRuntimeError::new_err(format!("serialising: {e}")))
}

/// A count or id given as a Python int: negative or beyond the platform's
/// range is bad input, named. (Taken as i128 so that neither is an
/// OverflowError before it can be named.)
fn index(what: &str, v: i128) -> PyResult<usize> {
    usize::try_from(v).map_err(|_| {
        PyValueError::new_err(format!(
            "{what} = {v}: expected a non-negative integer below 2^{}",
            usize::BITS
        ))
    })
}

fn indices(what: &str, v: &[i128]) -> PyResult<Vec<usize>> {
    v.iter().map(|&x| index(what, x)).collect()
}

/// An undirected simple graph on nodes 0..n−1: the graphs `topology` reads and
/// the runtime runs on. Build one from an edge list (`Graph(n, edges)`), parse
/// any file format the project reads (`Graph.parse(text)`), or draw one with
/// `random_regular` and the other generators.
#[pyclass(name = "Graph", module = "grounding_swarm", frozen, eq, hash)]
#[derive(PartialEq, Hash)]
pub struct PyGraph {
    inner: Graph,
}

#[pymethods]
impl PyGraph {
    /// Graph(n, edges): `edges` is a sequence of node pairs (lists, tuples or
    /// an E×2 array). Self-loops, repeated edges and ids ≥ n are refused with
    /// the edge named.
    #[new]
    fn new(n: i128, edges: Vec<Vec<i128>>) -> PyResult<Self> {
        let n = index("n", n)?;
        let mut pairs = Vec::with_capacity(edges.len());
        for (k, e) in edges.iter().enumerate() {
            match e.as_slice() {
                &[i, j] => pairs.push((index("a node id", i)?, index("a node id", j)?)),
                _ => {
                    return Err(PyValueError::new_err(format!(
                        "edge {k} has {} entries; an edge is a pair of node ids",
                        e.len()
                    )));
                }
            }
        }
        Ok(PyGraph {
            inner: Graph::from_edges(n, &pairs).map_err(raise)?,
        })
    }

    /// Parses any graph format the project reads: its JSON (`{"n", "edges"}`),
    /// networkx's node-link JSON, or an edge list.
    #[staticmethod]
    fn parse(text: &str) -> PyResult<Self> {
        Ok(PyGraph {
            inner: Graph::parse(text).map_err(raise)?,
        })
    }

    /// Number of nodes.
    #[getter]
    fn n(&self) -> usize {
        self.inner.n()
    }

    /// The edges (i, j), i < j, ascending.
    #[getter]
    fn edges(&self) -> Vec<(usize, usize)> {
        self.inner.edges().to_vec()
    }

    /// The degree of every node.
    #[getter]
    fn degrees(&self) -> Vec<usize> {
        (0..self.inner.n()).map(|v| self.inner.degree(v)).collect()
    }

    /// d when every node has degree d, else None.
    #[getter]
    fn regular_degree(&self) -> Option<usize> {
        self.inner.regular_degree()
    }

    /// The neighbours of node v, ascending.
    fn neighbors(&self, v: i128) -> PyResult<Vec<usize>> {
        let v = index("node", v)?;
        if v >= self.inner.n() {
            return Err(PyValueError::new_err(format!(
                "node {v} is not in a graph of {} nodes",
                self.inner.n()
            )));
        }
        Ok(self.inner.neighbors(v).to_vec())
    }

    /// Whether every node can be reached from node 0.
    fn is_connected(&self) -> bool {
        self.inner.check_connected().is_ok()
    }

    /// The project's JSON graph format, as `topology generate` writes it.
    fn to_json(&self) -> String {
        self.inner.to_json()
    }

    fn __len__(&self) -> usize {
        self.inner.n()
    }

    fn __repr__(&self) -> String {
        let reg = self
            .inner
            .regular_degree()
            .map(|d| format!(", {d}-regular"))
            .unwrap_or_default();
        format!(
            "Graph(n={}, {} edges{reg})",
            self.inner.n(),
            self.inner.edges().len()
        )
    }

    /// Pickles as Graph(n, edges).
    fn __reduce__(slf: &Bound<'_, Self>) -> PyResult<(Py<PyAny>, GraphArgs)> {
        let this = slf.get();
        Ok((
            slf.get_type().into_any().unbind(),
            (this.inner.n(), this.inner.edges().to_vec()),
        ))
    }
}

/// The arguments that rebuild a graph: (n, edges).
type GraphArgs = (usize, Vec<(usize, usize)>);

fn graph(g: Graph) -> PyGraph {
    PyGraph { inner: g }
}

/// A random d-regular graph, the runtime's own: the same seed and method give
/// the same graph as `topology generate --n N --d D --seed S --method M` and as
/// a scenario's `[graph]`.
#[pyfunction]
#[pyo3(signature = (n, d, seed = 1, method = "auto"))]
fn random_regular(py: Python<'_>, n: i128, d: i128, seed: i128, method: &str) -> PyResult<PyGraph> {
    let (n, d) = (index("n", n)?, index("d", d)?);
    let seed = u64::try_from(seed).map_err(|_| {
        PyValueError::new_err(format!("seed = {seed}: expected a non-negative integer"))
    })?;
    let method = RegularMethod::from_name(method).map_err(raise)?;
    py.detach(|| generate::random_regular(n, d, seed, method))
        .map(graph)
        .map_err(raise)
}

/// The cycle C_n.
#[pyfunction]
fn cycle(n: i128) -> PyResult<PyGraph> {
    generate::cycle(index("n", n)?).map(graph).map_err(raise)
}

/// The complete graph K_n.
#[pyfunction]
fn complete(n: i128) -> PyResult<PyGraph> {
    generate::complete(index("n", n)?).map(graph).map_err(raise)
}

/// The circulant graph C_n(offsets).
#[pyfunction]
fn circulant(n: i128, offsets: Vec<i128>) -> PyResult<PyGraph> {
    generate::circulant(index("n", n)?, &indices("an offset", &offsets)?)
        .map(graph)
        .map_err(raise)
}

/// The Petersen graph.
#[pyfunction]
fn petersen() -> PyGraph {
    graph(generate::petersen())
}

fn dynamics(a: Option<Vec<Vec<f64>>>, b: Option<Vec<Vec<f64>>>) -> PyResult<Option<Dynamics>> {
    match (a, b) {
        (Some(a), Some(b)) => Ok(Some(
            Dynamics::new(
                linalg::from_rows("A", &a).map_err(raise)?,
                linalg::from_rows("B", &b).map_err(raise)?,
            )
            .map_err(raise)?,
        )),
        (None, None) => Ok(None),
        _ => Err(raise(Error::Dimension("a and b go together".into()))),
    }
}

fn required(d: Option<Dynamics>) -> PyResult<Dynamics> {
    d.ok_or_else(|| raise(Error::Dimension("this question needs a and b".into())))
}

fn ground_set(g: &Graph, ground: Option<Vec<i128>>) -> PyResult<Option<GroundSet>> {
    ground
        .map(|v| GroundSet::new(g.n(), &indices("a grounded node", &v)?).map_err(raise))
        .transpose()
}

fn finite(name: &str, v: Option<f64>) -> PyResult<Option<f64>> {
    match v {
        Some(x) if !x.is_finite() => Err(raise(Error::NotFinite(name.into()))),
        _ => Ok(v),
    }
}

fn method(name: &str) -> PyResult<Method> {
    Method::from_name(name).map_err(raise)
}

/// `topology analyze --json`, as JSON text.
#[pyfunction]
#[pyo3(signature = (graph, a = None, b = None, ground = None, k = None, target = None, zeta = None, method = "auto", all_eigenvalues = false, max_added = DEFAULT_MAX_ADDED as i128))]
#[allow(clippy::too_many_arguments)]
fn analyze(
    py: Python<'_>,
    graph: &Bound<'_, PyGraph>,
    a: Option<Vec<Vec<f64>>>,
    b: Option<Vec<Vec<f64>>>,
    ground: Option<Vec<i128>>,
    k: Option<Vec<f64>>,
    target: Option<f64>,
    zeta: Option<f64>,
    method: &str,
    all_eigenvalues: bool,
    max_added: i128,
) -> PyResult<String> {
    let g = &graph.get().inner;
    let d = dynamics(a, b)?;
    let k = match (k, &d) {
        (Some(k), Some(d)) => Some(d.gain(&k).map_err(raise)?),
        (Some(_), None) => {
            return Err(raise(Error::Dimension("a gain k needs a and b".into())));
        }
        (None, _) => None,
    };
    let opts = AnalyzeOptions {
        ground: ground_set(g, ground)?,
        dynamics: d,
        k,
        target: finite("target", target)?,
        zeta: finite("zeta", zeta)?,
        method: self::method(method)?,
        all_eigenvalues,
        max_added: index("max_added", max_added)?,
    };
    let report = py.detach(|| analysis::analyze(g, &opts)).map_err(raise)?;
    to_json(&report)
}

/// `topology design --json`, as JSON text; no gain raises `NoAnswerError`
/// with the interval, δ and M(A) it computed.
#[pyfunction]
#[pyo3(signature = (graph, a, b, ground = None, robust = false, zeta = None, method = "auto"))]
#[allow(clippy::too_many_arguments)]
fn design(
    py: Python<'_>,
    graph: &Bound<'_, PyGraph>,
    a: Vec<Vec<f64>>,
    b: Vec<Vec<f64>>,
    ground: Option<Vec<i128>>,
    robust: bool,
    zeta: Option<f64>,
    method: &str,
) -> PyResult<String> {
    let g = &graph.get().inner;
    let d = required(dynamics(Some(a), Some(b))?)?;
    let set = ground_set(g, ground)?;
    let what = match (&set, robust) {
        (Some(_), true) => {
            return Err(PyValueError::new_err(
                "robust designs one gain for every single grounding; give no ground with it",
            ));
        }
        (_, true) => DesignFor::Robust,
        (Some(s), false) => DesignFor::Grounded(s),
        (None, false) => DesignFor::Leaderless,
    };
    let (zeta, method) = (finite("zeta", zeta)?, self::method(method)?);
    match py
        .detach(|| answer::design(g, &d, what, zeta, method))
        .map_err(raise)?
    {
        DesignAnswer::Gain(design) => to_json(&design),
        DesignAnswer::NoGain(no, e) => {
            Err(NoAnswerError::new_err((e.to_string(), Some(to_json(&no)?))))
        }
    }
}

/// `topology countermeasure --json`, as JSON text, and the note the command
/// line prints on stderr (no leaderless gain to check), if any.
#[pyfunction]
#[pyo3(signature = (graph, a, b, ground, k = None, target = None, method = "auto", max_added = DEFAULT_MAX_ADDED as i128, min_added = 0, strategy = "greedy", budget = DEFAULT_EXACT_BUDGET as i128, seed = DEFAULT_RANDOM_SEED as i128))]
#[allow(clippy::too_many_arguments)]
fn countermeasure(
    py: Python<'_>,
    graph: &Bound<'_, PyGraph>,
    a: Vec<Vec<f64>>,
    b: Vec<Vec<f64>>,
    ground: Vec<i128>,
    k: Option<Vec<f64>>,
    target: Option<f64>,
    method: &str,
    max_added: i128,
    min_added: i128,
    strategy: &str,
    budget: i128,
    seed: i128,
) -> PyResult<(String, Option<String>)> {
    let g = &graph.get().inner;
    let d = required(dynamics(Some(a), Some(b))?)?;
    let set = GroundSet::new(g.n(), &indices("a grounded node", &ground)?).map_err(raise)?;
    let sel = Selection {
        strategy: Strategy::from_name(
            strategy,
            Some(index("budget", budget)? as u64),
            Some(index("seed", seed)? as u64),
        )
        .map_err(raise)?,
        min_added: index("min_added", min_added)?,
        max_added: index("max_added", max_added)?,
    };
    let k = k.map(|k| d.gain(&k)).transpose().map_err(raise)?;
    let (target, method) = (finite("target", target)?, self::method(method)?);
    let answer = py
        .detach(|| answer::countermeasure(g, &d, &set, k, target, method, &sel))
        .map_err(raise)?;
    Ok((to_json(&answer.countermeasure)?, answer.note))
}

/// `topology cheeger --json`, as JSON text.
#[pyfunction]
fn cheeger(py: Python<'_>, graph: &Bound<'_, PyGraph>) -> PyResult<String> {
    let g = &graph.get().inner;
    to_json(&py.detach(|| answer::cheeger(g)).map_err(raise)?)
}

/// Every eigenvalue of L, or of L̄(S) with `ground`, ascending.
#[pyfunction]
#[pyo3(signature = (graph, ground = None))]
fn eigenvalues(
    py: Python<'_>,
    graph: &Bound<'_, PyGraph>,
    ground: Option<Vec<i128>>,
) -> PyResult<Vec<f64>> {
    let g = &graph.get().inner;
    let set = ground_set(g, ground)?;
    py.detach(|| answer::eigenvalues(g, set.as_ref()))
        .map_err(raise)
}

/// The module.
#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyGraph>()?;
    m.add("NoAnswerError", m.py().get_type::<NoAnswerError>())?;
    m.add("DEFAULT_MAX_ADDED", DEFAULT_MAX_ADDED)?;
    m.add("MAX_GRAPH_FILE", topology::graph::MAX_GRAPH_FILE)?;
    m.add("DENSE_LIMIT", topology::spectrum::DENSE_LIMIT)?;
    for f in [
        wrap_pyfunction!(random_regular, m)?,
        wrap_pyfunction!(cycle, m)?,
        wrap_pyfunction!(complete, m)?,
        wrap_pyfunction!(circulant, m)?,
        wrap_pyfunction!(petersen, m)?,
        wrap_pyfunction!(analyze, m)?,
        wrap_pyfunction!(design, m)?,
        wrap_pyfunction!(countermeasure, m)?,
        wrap_pyfunction!(cheeger, m)?,
        wrap_pyfunction!(eigenvalues, m)?,
    ] {
        m.add_function(f)?;
    }
    Ok(())
}
