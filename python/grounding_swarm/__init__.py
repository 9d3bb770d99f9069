"""grounding_swarm: the analysis of grounding-swarm from Python, and a reader
for its run directories.

The numbers are the ``topology`` crate's own, computed by the same code as the
``topology`` command line: ``analyze`` returns the dict ``topology analyze
--json`` prints, ``random_regular`` draws the runtime's own graph (the
xoshiro256** / Steger–Wormald stream, which networkx cannot reproduce), and
``design`` returns ``topology design --json``. Every graph argument accepts a
:class:`Graph`, a ``networkx.Graph``, a ``(n, edges)`` pair or an edge list;
matrices are nested lists or numpy arrays.

Bad input (a ragged matrix, a node id >= n, a disconnected graph, NaN) raises
``ValueError`` with the command line's message. A valid question with no
answer (no stabilising gain exists, or none was certified) raises
:class:`NoAnswer`, whose ``computed`` holds what was found on the way.

>>> import grounding_swarm as gs
>>> g = gs.random_regular(20, 6, seed=1051)
>>> r = gs.analyze(g, a=[[1.07, 1], [0, 1]], b=[0, 1], ground=[0])
>>> r["grounded"]["delta"] < r["dynamics"]["unstable_product"]
True
"""

import json
import numbers
import os
import stat
import warnings

import numpy as np

from . import _native
from ._native import Graph, circulant, complete, cycle, petersen
from .run import FORMAT_VERSION, Run, read_run

__all__ = [
    "Graph",
    "NoAnswer",
    "Run",
    "FORMAT_VERSION",
    "analyze",
    "as_graph",
    "cheeger",
    "circulant",
    "complete",
    "countermeasure",
    "cycle",
    "design",
    "from_networkx",
    "laplacian_eigenvalues",
    "petersen",
    "random_regular",
    "read_graph",
    "read_run",
    "to_networkx",
]

DEFAULT_MAX_ADDED = _native.DEFAULT_MAX_ADDED


class NoAnswer(RuntimeError):
    """A valid question with no answer (the command line's exit 1): no
    stabilising gain exists for the interval, the Riccati iteration found no
    certificate, or a solver gave up. ``computed`` is what was found on the way
    (for a design: the interval, its delta and M(A)), or None."""

    def __init__(self, message, computed=None):
        super().__init__(message)
        self.computed = computed


def _call(f, *args, **kwargs):
    try:
        return f(*args, **kwargs)
    except _native.NoAnswerError as e:
        message, computed = e.args
        raise NoAnswer(message, None if computed is None else json.loads(computed)) from None


def random_regular(n, d, seed=1, method="auto"):
    """The random d-regular graph the runtime draws for ``[graph] n, d, seed``:
    equal to ``topology generate --n N --d D --seed S --method M``. ``method``
    is ``"auto"`` (pairing for d <= 4, Steger–Wormald above), ``"pairing"`` or
    ``"steger-wormald"``."""
    return _call(_native.random_regular, n, d, seed, method)


def read_graph(path):
    """Reads a graph file in any format the project reads (its JSON,
    networkx's node-link JSON, an edge list). Like ``topology --graph``, it
    refuses what is not a regular file, or one over 1 GiB, before reading it."""
    path = os.fspath(path)
    st = os.stat(path)
    if not stat.S_ISREG(st.st_mode):
        raise ValueError(f"graph file {path} is not a regular file")
    if st.st_size > _native.MAX_GRAPH_FILE:
        raise ValueError(f"graph file {path} is larger than {_native.MAX_GRAPH_FILE} bytes")
    try:
        with open(path, encoding="utf-8") as f:
            text = f.read()
    except UnicodeDecodeError as e:
        raise ValueError(f"graph file {path}: not UTF-8 text ({e})") from None
    try:
        return Graph.parse(text)
    except ValueError as e:
        raise ValueError(f"in {path}: {e}") from None


def _is_int(v):
    return isinstance(v, numbers.Integral) and not isinstance(v, (bool, np.bool_))


def _identity_labels(g):
    """Whether a networkx graph's nodes are the integers 0..n-1 (in any order)."""
    ids = list(g.nodes)
    return all(_is_int(v) for v in ids) and sorted(int(v) for v in ids) == list(range(len(ids)))


def from_networkx(g):
    """A networkx graph as a :class:`Graph`, by the rule ``topology`` applies
    to node-link JSON: node ids 0..n-1 are kept, any other labels are numbered
    in the order of ``g.nodes`` (so node i of the result is ``list(g.nodes)[i]``).
    Directed graphs and multigraphs are refused."""
    if g.is_directed():
        raise ValueError("a directed networkx graph: the consensus law runs on undirected graphs")
    if g.is_multigraph():
        raise ValueError("a networkx multigraph: a graph here has at most one edge per pair")
    if _identity_labels(g):
        index = {v: int(v) for v in g.nodes}
    else:
        index = {v: i for i, v in enumerate(g.nodes)}
    return Graph(len(index), [[index[u], index[v]] for u, v in g.edges()])


def to_networkx(g):
    """A :class:`Graph` (or anything :func:`as_graph` takes) as a
    ``networkx.Graph`` on nodes 0..n-1."""
    import networkx as nx

    g = as_graph(g)
    out = nx.Graph()
    out.add_nodes_from(range(g.n))
    out.add_edges_from(g.edges)
    return out


def _edge_rows(edges):
    if hasattr(edges, "tolist"):
        edges = edges.tolist()
    rows = []
    for k, e in enumerate(edges):
        if not hasattr(e, "__iter__") or isinstance(e, (str, bytes)):
            raise ValueError(f"edge {k} is {e!r}; an edge is a pair of node ids")
        e = list(e)
        if not all(_is_int(v) for v in e):
            raise ValueError(f"edge {k} is {e!r}; node ids are integers")
        rows.append([int(v) for v in e])
    return rows


def _is_networkx(g):
    return hasattr(g, "is_directed") and hasattr(g, "nodes") and hasattr(g, "is_multigraph")


def as_graph(g):
    """Any graph argument as a :class:`Graph`: a Graph, a networkx graph (see
    :func:`from_networkx`), an ``(n, edges)`` pair, or an edge list (n is then
    the largest id + 1)."""
    if isinstance(g, Graph):
        return g
    if _is_networkx(g):
        return from_networkx(g)
    if isinstance(g, (tuple, list)) and len(g) == 2 and _is_int(g[0]):
        return Graph(int(g[0]), _edge_rows(g[1]))
    if isinstance(g, (str, bytes, dict)) or not hasattr(g, "__iter__"):
        raise TypeError(
            f"a graph is a grounding_swarm.Graph, a networkx graph, an (n, edges) pair or an edge list, not {type(g).__name__}"
        )
    rows = _edge_rows(g)
    n = 1 + max((max(e) for e in rows if len(e) > 0), default=-1)
    return Graph(n, rows)


def _graph_for_nodes(g, ground):
    """The graph, refusing node ids given with a networkx graph whose labels
    are not 0..n-1: they would be read as positions in ``g.nodes``."""
    if ground is not None and _is_networkx(g) and not _identity_labels(g):
        raise ValueError(
            "this networkx graph's nodes are not 0..n-1, so ground would be read as positions in "
            "G.nodes, not as its labels: relabel it (networkx.convert_node_labels_to_integers(G, "
            "label_attribute='label') keeps them) and give positions"
        )
    return as_graph(g)


def _listed(name, v, what):
    """A sequence (a numpy array's too) as a list; anything else is named."""
    if hasattr(v, "tolist"):
        v = v.tolist()
    if isinstance(v, (str, bytes)) or not hasattr(v, "__iter__"):
        raise ValueError(f"{name.upper()} is {what}, not {type(v).__name__}")
    return list(v)


def _numbers(v):
    """The floats of a flat list of numbers, or None when it is not one."""
    return [float(x) for x in v] if all(isinstance(x, numbers.Real) for x in v) else None


def _matrix(name, m):
    """Rows of a matrix for the extension, which checks their lengths and values
    (a ragged or NaN matrix is named there, as on the command line)."""
    if m is None:
        return None
    m = _listed(name, m, "a matrix (nested lists or a numpy array)")
    rows = []
    for r, row in enumerate(m):
        if isinstance(row, (str, bytes)) or not hasattr(row, "__iter__"):
            raise ValueError(f"{name.upper()}: row {r} is {row!r}, not a row of numbers")
        row = list(row)
        for v in row:
            if not isinstance(v, numbers.Real):
                raise ValueError(f"{name.upper()}: row {r} holds {v!r}, not a number")
        rows.append([float(v) for v in row])
    return rows


def _column(name, b):
    """B given as a flat vector [b1, ..., bn] is the column it means."""
    if b is None:
        return None
    b = _listed(name, b, "a matrix (nested lists or a numpy array)")
    flat = _numbers(b)
    return [[x] for x in flat] if flat is not None else _matrix(name, b)


def _vector(name, v):
    """K as a flat list (a 1 x n matrix is flattened)."""
    if v is None:
        return None
    v = _listed(name, v, "a vector of numbers")
    flat = _numbers(v)
    return flat if flat is not None else [x for row in _matrix(name, v) for x in row]


def _nodes(v):
    """Node ids: an int or a sequence of ints (numpy's too); booleans are not
    ids (a mask is ``numpy.flatnonzero(mask)``)."""
    if v is None:
        return None
    if hasattr(v, "dtype") and v.dtype == bool:
        raise ValueError("ground is a boolean mask; give node ids (numpy.flatnonzero(mask))")
    if hasattr(v, "tolist"):
        v = v.tolist()
    items = [v] if not hasattr(v, "__iter__") or isinstance(v, (str, bytes)) else list(v)
    for x in items:
        if not _is_int(x):
            raise ValueError(f"ground holds {x!r}; node ids are integers")
    return [int(x) for x in items]


def analyze(
    graph,
    a=None,
    b=None,
    ground=None,
    k=None,
    target=None,
    zeta=None,
    method="auto",
    all_eigenvalues=False,
    max_added=DEFAULT_MAX_ADDED,
):
    """Spectra, eigenratios, consensusability, gain radii and the greedy
    countermeasure: the dict ``topology analyze --json`` prints, with the same
    keys and the same numbers.

    ``a`` (n x n) and ``b`` (n x 1, or a flat vector) give the agents'
    dynamics; ``ground`` the grounded nodes; ``k`` a gain to check (designed
    for the leaderless network when absent); ``target`` replaces M(A) as the
    bound the countermeasure must beat; ``method`` is ``"auto"``, ``"dense"``
    or ``"sparse"`` (Lanczos)."""
    text = _call(
        _native.analyze,
        _graph_for_nodes(graph, ground),
        _matrix("a", a),
        _column("b", b),
        _nodes(ground),
        _vector("k", k),
        target,
        zeta,
        method,
        all_eigenvalues,
        max_added,
    )
    return json.loads(text)


def design(graph, a, b, ground=None, robust=False, zeta=None, method="auto"):
    """A gain K by the modified algebraic Riccati inequality: for the
    leaderless network, for the network grounded at ``ground``, or
    (``robust=True``) one K for the leaderless network and every single
    grounding. Returns the dict ``topology design --json`` prints; raises
    :class:`NoAnswer` (with the interval, delta and M(A) in ``computed``) when
    there is no gain."""
    text = _call(
        _native.design,
        _graph_for_nodes(graph, ground),
        _matrix("a", a),
        _column("b", b),
        _nodes(ground),
        robust,
        zeta,
        method,
    )
    return json.loads(text)


def countermeasure(
    graph,
    a,
    b,
    ground,
    k=None,
    target=None,
    method="auto",
    max_added=DEFAULT_MAX_ADDED,
    min_added=0,
    strategy="greedy",
    budget=None,
    seed=None,
):
    """Grounds more nodes after ``ground`` until the network is consensusable
    again and a stabilising gain exists: the dict ``topology countermeasure
    --json`` prints. ``strategy`` picks the nodes: "greedy" (Lemma 3, one at a
    time), "exact" (a smallest set, the largest δ̄ among those, within
    ``budget`` grounded spectra), "degree" or "random" (by ``seed``). ``k`` is
    the gain in use (the designed leaderless one when absent)."""
    extra = {}
    if budget is not None:
        extra["budget"] = budget
    if seed is not None:
        extra["seed"] = seed
    text, note = _call(
        _native.countermeasure,
        _graph_for_nodes(graph, ground),
        _matrix("a", a),
        _column("b", b),
        _nodes(ground),
        _vector("k", k),
        target,
        method,
        max_added,
        min_added,
        strategy,
        **extra,
    )
    if note is not None:
        warnings.warn(note, stacklevel=2)
    return json.loads(text)


def cheeger(graph):
    """The exact Cheeger constant h(G) (n <= 24) and the paper's bounds from it
    (eqs. 12, 13): the dict ``topology cheeger --json`` prints."""
    return json.loads(_call(_native.cheeger, as_graph(graph)))


def laplacian_eigenvalues(graph, ground=None):
    """Every eigenvalue of the Laplacian L, or of the grounded Laplacian
    L̄(S) with ``ground``, ascending, as a numpy array (dense solver; up to
    10,000 rows).

    Like every call here it runs in native code with the GIL released, and
    Ctrl-C is seen when it returns."""
    return np.asarray(_call(_native.eigenvalues, _graph_for_nodes(graph, ground), _nodes(ground)), dtype=float)
