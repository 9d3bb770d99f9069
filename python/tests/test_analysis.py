"""The analysis from Python equals the command line's, number for number."""

import json
import warnings

import networkx as nx
import numpy as np
import pytest
from conftest import run_cli

import grounding_swarm as gs

try:  # Python 3.11+
    import tomllib
except ModuleNotFoundError:
    import tomli as tomllib


def matrix_text(m):
    """A matrix in the command line's syntax, each float written exactly."""
    rows = m if isinstance(m[0], list) else [[v] for v in m]
    return ";".join(",".join(repr(float(v)) for v in row) for row in rows)


def shipped(root):
    """(name, graph spec, dynamics) of every shipped scenario with a random graph."""
    out = []
    for path in sorted((root / "scenarios").glob("*.toml")):
        s = tomllib.loads(path.read_text())
        g = s["graph"]
        if "n" in g:
            out.append((path.stem, g, s["dynamics"]))
    assert len(out) >= 8, out
    return out


def generate(bins, tmp_path, n, d, seed, method="auto"):
    path = tmp_path / f"g-{n}-{d}-{seed}-{method}.json"
    run_cli(bins, "topology", "generate", "--n", n, "--d", d, "--seed", seed, "--method", method, "-o", path)
    return path


def cli_json(bins, *args):
    return json.loads(run_cli(bins, "topology", *args, "--json").stdout)


def test_analyze_equals_the_command_line_for_every_shipped_scenario(bins, root, tmp_path):
    for name, spec, dyn in shipped(root):
        g = gs.random_regular(spec["n"], spec["d"], seed=spec["seed"], method=spec.get("method", "auto"))
        path = generate(bins, tmp_path, spec["n"], spec["d"], spec["seed"], spec.get("method", "auto"))
        assert g == gs.read_graph(path), name
        a, b = dyn["a"], dyn["b"]
        flags = ["--graph", path, "--a", matrix_text(a), "--b", matrix_text(b)]
        plain = cli_json(bins, "analyze", *flags)
        assert gs.analyze(g, a=a, b=b) == plain, name
        assert gs.analyze(g, a=np.array(a), b=np.array(b)) == plain, name
        assert gs.analyze(g) == cli_json(bins, "analyze", "--graph", path), name
        for ground in ([0], [3, 11]):
            text = ",".join(map(str, ground))
            assert gs.analyze(g, a=a, b=b, ground=ground) == cli_json(
                bins, "analyze", *flags, "--ground", text
            ), (name, ground)
            # A given gain: the designed one, perturbed, written exactly.
            k = [v * 0.9 for v in plain["gain"]["k"]] if "gain" in plain else [0.01] * len(a)
            assert gs.analyze(g, a=a, b=b, ground=ground, k=k) == cli_json(
                bins, "analyze", *flags, "--ground", text, "--k", ",".join(map(repr, k))
            ), (name, ground)


def test_design_countermeasure_and_cheeger_equal_the_command_line(bins, tmp_path):
    path = generate(bins, tmp_path, 20, 6, 1051)
    g = gs.read_graph(path)
    stable = [[1.02, 1.0], [0.0, 1.0]]
    b = [0.0, 1.0]
    flags = ["--graph", path, "--a", matrix_text(stable), "--b", matrix_text(b)]
    assert gs.design(g, stable, b) == cli_json(bins, "design", *flags)
    assert gs.design(g, stable, b, ground=[0]) == cli_json(bins, "design", *flags, "--ground", "0")
    assert gs.design(g, stable, b, robust=True) == cli_json(bins, "design", *flags, "--robust")
    assert gs.design(g, stable, b, zeta=0.8) == cli_json(bins, "design", *flags, "--zeta", "0.8")

    unstable = [[1.07, 1.0], [0.0, 1.0]]
    flags = ["--graph", path, "--a", matrix_text(unstable), "--b", matrix_text(b)]
    # No gain: the CLI prints what it computed and exits 1; Python raises
    # NoAnswer with the same dict.
    p = run_cli(bins, "topology", "design", *flags, "--ground", "0", "--json", check=False)
    assert p.returncode == 1
    with pytest.raises(gs.NoAnswer) as e:
        gs.design(g, unstable, b, ground=[0])
    assert e.value.computed == json.loads(p.stdout)
    assert str(e.value) in p.stderr
    assert e.value.computed["delta"] < e.value.computed["unstable_product"]

    for extra, kwargs in [
        ([], {}),
        (["--min-added", "2"], {"min_added": 2}),
        (["--k", "0.04,0.2"], {"k": [0.04, 0.2]}),
        (["--target", "1.1"], {"target": 1.1}),
        (["--target", "1.2", "--strategy", "exact"], {"target": 1.2, "strategy": "exact"}),
        (["--strategy", "exact", "--budget", "500"], {"strategy": "exact", "budget": 500}),
        (["--strategy", "random", "--seed", "4"], {"strategy": "random", "seed": 4}),
        (["--strategy", "degree"], {"strategy": "degree"}),
    ]:
        assert gs.countermeasure(g, unstable, b, ground=[0], **kwargs) == cli_json(
            bins, "countermeasure", *flags, "--ground", "0", *extra
        ), extra

    p = generate(bins, tmp_path, 16, 3, 5)
    assert gs.cheeger(gs.read_graph(p)) == cli_json(bins, "cheeger", "--graph", p)


def test_a_countermeasure_without_a_leaderless_gain_warns_as_the_cli_notes(bins, tmp_path):
    path = generate(bins, tmp_path, 20, 6, 1051)
    g = gs.read_graph(path)
    a, b = [[1.8, 1.0], [0.0, 1.0]], [0.0, 1.0]  # M(A) = 1.8 > δ = 1.654: no leaderless gain
    p = run_cli(
        bins, "topology", "countermeasure", "--graph", path, "--a", matrix_text(a), "--b", matrix_text(b),
        "--ground", "0", "--json",
    )
    assert "no leaderless K to check" in p.stderr
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        assert gs.countermeasure(g, a, b, ground=0) == json.loads(p.stdout)
    assert any("no leaderless K to check" in str(x.message) for x in w)


@pytest.mark.parametrize("n,d", [(20, 6), (50, 4), (31, 2), (40, 3), (100, 8)])
def test_random_regular_is_the_runtime_graph(bins, tmp_path, n, d):
    methods = ["auto", "steger-wormald"] + (["pairing"] if d <= 4 else [])
    for method in methods:
        for seed in (0, 1, 2, 7, 1051, 31337):
            path = generate(bins, tmp_path, n, d, seed, method)
            g = gs.random_regular(n, d, seed=seed, method=method)
            assert g.to_json() == path.read_text(), (n, d, seed, method)
            assert g.regular_degree == d and g.n == n and len(g.edges) == n * d // 2


def laplacian(g):
    m = np.zeros((g.n, g.n))
    for i, j in g.edges:
        m[i, j] = m[j, i] = -1.0
    m[np.diag_indices(g.n)] = -m.sum(axis=1)
    return m


def test_eigenvalues_equal_numpy(tmp_path):
    for g in [gs.random_regular(20, 6, seed=1051), gs.random_regular(200, 4, seed=3), gs.petersen(), gs.cycle(9)]:
        lap = laplacian(g)
        assert np.allclose(gs.laplacian_eigenvalues(g), np.linalg.eigvalsh(lap), rtol=0, atol=1e-10)
        for ground in ([0], [1, 4, 7]):
            keep = [v for v in range(g.n) if v not in ground]
            want = np.linalg.eigvalsh(lap[np.ix_(keep, keep)])
            got = gs.laplacian_eigenvalues(g, ground=ground)
            assert isinstance(got, np.ndarray) and got.shape == want.shape
            assert np.max(np.abs(got - want)) <= 1e-10


def test_graphs_in_every_form(bins, tmp_path):
    g = gs.random_regular(20, 6, seed=1051)
    edges = g.edges
    assert gs.as_graph((20, edges)) == g
    assert gs.as_graph((20, [list(e) for e in edges])) == g
    assert gs.as_graph((20, np.array(edges))) == g
    assert gs.as_graph(edges) == g  # n = largest id + 1
    assert gs.Graph(20, edges).degrees == [6] * 20
    assert gs.to_networkx(g).number_of_edges() == 60
    assert gs.from_networkx(gs.to_networkx(g)) == g
    import pickle

    assert pickle.loads(pickle.dumps(g)) == g
    # Labels other than 0..n-1 are numbered in node order, as topology does
    # with node-link JSON that networkx writes.
    relabelled = nx.relabel_nodes(gs.to_networkx(g), {v: f"agent-{v}" for v in range(20)})
    path = tmp_path / "node-link.json"
    try:
        data = nx.node_link_data(relabelled, edges="edges")  # networkx >= 3.4
    except TypeError:
        data = nx.node_link_data(relabelled)  # older: "links", which topology reads too
    path.write_text(json.dumps(data))
    a, b = [[1.07, 1.0], [0.0, 1.0]], [0.0, 1.0]
    want = cli_json(bins, "analyze", "--graph", path, "--a", matrix_text(a), "--b", matrix_text(b))
    assert gs.analyze(relabelled, a=a, b=b) == want
    # Node ids with labelled nodes would be positions, not labels: refused.
    with pytest.raises(ValueError, match="not 0..n-1, so ground would be read as positions"):
        gs.analyze(relabelled, a=a, b=b, ground=[0])
    shifted = nx.relabel_nodes(gs.to_networkx(g), {v: v + 1 for v in range(20)})
    with pytest.raises(ValueError, match="relabel it"):
        gs.laplacian_eigenvalues(shifted, ground=[1])
    # Relabelled to 0..n-1 in node order, the positions are the ids.
    back = nx.convert_node_labels_to_integers(relabelled, label_attribute="label")
    want = cli_json(bins, "analyze", "--graph", path, "--a", matrix_text(a), "--b", matrix_text(b), "--ground", "0")
    assert gs.analyze(back, a=a, b=b, ground=[0]) == want
    # Graphs hash by their edges (usable as dict keys and in sets).
    assert len({g, gs.random_regular(20, 6, seed=1051), gs.random_regular(20, 6, seed=2)}) == 2


GRAPH = gs.random_regular(20, 6, seed=1051)
A, B = [[1.07, 1.0], [0.0, 1.0]], [0.0, 1.0]


@pytest.mark.parametrize(
    "call,cli,message",
    [
        (lambda: gs.analyze(GRAPH, a=[[1.07, 1.0], [0.0]], b=B), ["--a", "1.07,1;0", "--b", "0;1"], "row 1 has 1 entries"),
        (lambda: gs.analyze(GRAPH, a=A, b=[0.0, 1.0, 2.0]), ["--a", "1.07,1;0,1", "--b", "0;1;2"], "B must be 2×1"),
        (lambda: gs.analyze(GRAPH, a=A, b=B, k=[0.1]), ["--a", "1.07,1;0,1", "--b", "0;1", "--k", "0.1"], "K must be 1×2"),
        (lambda: gs.analyze(GRAPH, ground=[20]), ["--ground", "20"], "node 20 does not exist"),
        (lambda: gs.analyze(GRAPH, ground=[3, 3]), ["--ground", "3,3"], "invalid grounded set"),
        (lambda: gs.analyze(GRAPH, a=A, b=B, ground=[0], target=float("nan")), None, "target contains NaN"),
        (lambda: gs.analyze(GRAPH, a=[[1.07, 1.0], [float("nan"), 1.0]], b=B), None, "A (row 1, entry NaN) contains NaN"),
        (lambda: gs.analyze(GRAPH, a=A, b=[float("inf"), 1.0]), None, "B (row 0, entry inf) contains NaN or infinity"),
        (lambda: gs.analyze(GRAPH, a=A, b=B, k=[float("nan"), 0.2]), None, "K (row 0, entry NaN) contains NaN"),
        (lambda: gs.analyze(GRAPH, a=[[1.07, 1.0], 0.0], b=B), None, "A: row 1 is 0.0, not a row of numbers"),
        (lambda: gs.analyze(GRAPH, a=[1.07, 1.0], b=B), None, "A: row 0 is 1.07"),
        (lambda: gs.analyze(GRAPH, a=np.zeros((2, 2, 2)), b=B), None, "A: row 0 holds [0.0, 0.0], not a number"),
        (lambda: gs.analyze(GRAPH, a="1,1;0,1", b=B), None, "A is a matrix"),
        (lambda: gs.analyze(GRAPH, ground=[2**64]), None, "a grounded node = 18446744073709551616"),
        (lambda: gs.analyze(GRAPH, ground=np.array([True, False])), None, "boolean mask"),
        (lambda: gs.analyze(GRAPH, ground=True), None, "ground holds True"),
        (lambda: gs.analyze(GRAPH, ground=[1.0]), None, "ground holds 1.0"),
        (lambda: gs.countermeasure(GRAPH, A, B, ground=[0], max_added=-1), None, "max_added = -1"),
        (lambda: gs.countermeasure(GRAPH, A, B, ground=[0], strategy="best"), None, "greedy, exact, degree, random"),
        (lambda: gs.analyze(GRAPH, a=A, b=B, target=1.1), None, "a target sets the countermeasure's bound"),
        (lambda: gs.random_regular(20, 6, seed=-1), None, "seed = -1"),
        (lambda: gs.analyze(gs.cycle(20_000), method="dense"), None, "up to 10000 rows"),
        (lambda: gs.analyze(gs.cycle(20_000), all_eigenvalues=True), None, "up to 10000 rows"),
        (lambda: gs.as_graph((3, [(0, "1")])), None, "node ids are integers"),
        (lambda: gs.analyze(GRAPH, a=A), None, "a and b go together"),
        (lambda: gs.analyze(GRAPH, method="Dense"), None, "expected one of auto, dense, sparse"),
        (lambda: gs.random_regular(21, 3), None, "no 3-regular graph on 21 nodes"),
        (lambda: gs.random_regular(6, 6), None, "no 6-regular graph on 6 nodes"),
        (lambda: gs.random_regular(20, 6, method="fast"), None, "expected one of auto, pairing, steger-wormald"),
        (lambda: gs.random_regular(-3, 2), None, "n = -3"),
        (lambda: gs.Graph(3, [(0, 5)]), None, "edge [0, 5] names a node id >= n = 3"),
        (lambda: gs.Graph(3, [(0, 1, 2)]), None, "edge 0 has 3 entries"),
        (lambda: gs.Graph(3, [(1, 1)]), None, "edge [1, 1] is a self-loop"),
        (lambda: gs.Graph(3, [(0, 1), (1, 0)]), None, "edge [0, 1] is listed twice"),
        (lambda: gs.Graph(3, [(0, -1)]), None, "a node id = -1"),
        (lambda: gs.Graph(3, [(0, 2**64)]), None, "a node id = 18446744073709551616"),
        (lambda: gs.as_graph(nx.DiGraph([(0, 1), (1, 2)])), None, "a directed networkx graph"),
        (lambda: gs.as_graph(nx.MultiGraph([(0, 1), (0, 1)])), None, "a networkx multigraph"),
        (lambda: gs.as_graph(nx.Graph([(0, 0), (0, 1)])), None, "edge [0, 0] is a self-loop"),
        (lambda: gs.read_graph("/dev/zero"), None, "graph file /dev/zero is not a regular file"),
    ],
)
def test_bad_input_is_a_value_error_with_the_cli_message(bins, tmp_path, call, cli, message):
    with pytest.raises(ValueError) as e:
        call()
    assert message in str(e.value), str(e.value)
    if cli is not None:
        path = tmp_path / "g.json"
        path.write_text(GRAPH.to_json())
        p = run_cli(bins, "topology", "analyze", "--graph", path, *cli, check=False)
        assert p.returncode == 2 and str(e.value) in p.stderr, (p.stderr, str(e.value))


@pytest.mark.parametrize(
    "graph,message",
    [
        ('{"n": 3, "edges": [[0, 5]]}', "edge [0, 5] names a node id >= n = 3"),
        ('{"n": 4, "edges": [[0, 1], [2, 3]]}', "graph is disconnected"),
        ('{"n": 3, "edges": [[0, 1], [1, 2]], "x": 1}', "unknown field"),
    ],
)
def test_bad_graphs_are_named_as_on_the_command_line(bins, tmp_path, graph, message):
    path = tmp_path / "bad.json"
    path.write_text(graph)
    p = run_cli(bins, "topology", "analyze", "--graph", path, check=False)
    assert p.returncode == 2
    with pytest.raises(ValueError) as e:
        gs.analyze(gs.Graph.parse(graph))
    assert message in str(e.value) and str(e.value) in p.stderr, (str(e.value), p.stderr)
    with pytest.raises(ValueError):
        gs.analyze(gs.read_graph(path))


def test_nan_is_named_by_row_as_on_the_command_line(bins, tmp_path):
    path = tmp_path / "g.json"
    path.write_text(GRAPH.to_json())
    p = run_cli(bins, "topology", "analyze", "--graph", path, "--a", "1.07,1;nan,1", "--b", "0;1", check=False)
    assert p.returncode == 2 and 'A (row 1, entry "nan") contains NaN' in p.stderr, p.stderr
    with pytest.raises(ValueError, match=r"A \(row 1, entry NaN\) contains NaN"):
        gs.analyze(GRAPH, a=[[1.07, 1.0], [float("nan"), 1.0]], b=B)


def test_a_robust_design_with_no_gain_says_its_own_interval():
    with pytest.raises(gs.NoAnswer) as e:
        gs.design(GRAPH, A, B, robust=True)
    # [min λ̄1({v}), λN]: the upper end is L's, the lower end below L's λ2.
    laplacian = gs.analyze(GRAPH)["laplacian"]
    assert e.value.computed["interval"][1] == laplacian["lambda_max"]
    assert e.value.computed["interval"][0] < laplacian["lambda2"]
    assert e.value.computed["delta"] < e.value.computed["unstable_product"]
    assert gs.analyze(GRAPH, a=[[1.8, 1.0], [0.0, 1.0]], b=B)["gain_error"].startswith("no stabilising gain")


def test_the_module_example_runs():
    import doctest

    result = doctest.testmod(gs, raise_on_error=False, verbose=False)
    assert result.attempted >= 3 and result.failed == 0, result
