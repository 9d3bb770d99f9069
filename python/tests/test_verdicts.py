"""The `held` verdict checked against an independent computation of the
followers' limit in numpy: leaders frozen at a state A does not fix, at a large
common position, hold the followers at the fixed point of the step law — a
dense solve here, a per-mode one in the defender."""

import numpy as np
from conftest import run_cli

import grounding_swarm as gs

N, D = 14, 4
SCALE = 1e8


def scenario(seed, leaders, velocity):
    rng = np.random.default_rng(seed)
    states = []
    for i in range(N):
        if i in leaders:
            # Nearly together, with a velocity: a state the double integrator moves.
            states.append([SCALE + 0.5 * leaders.index(i), velocity])
        else:
            states.append([SCALE + rng.uniform(-1e6, 1e6), rng.uniform(-5, 5)])
    rows = ", ".join(f"[{p!r}, {v!r}]" for p, v in states)
    return f"""
name = "py-held"
steps = 4000

[graph]
n = {N}
d = {D}
seed = {seed}

[dynamics]
a = [[1.0, 1.0], [0.0, 1.0]]
b = [0.0, 1.0]

[initial]
states = [{rows}]

[[attack]]
nodes = {sorted(leaders)}
at = 0
mode = "freeze"
"""


def laplacian(graph):
    lap = np.zeros((graph.n, graph.n))
    for a, b in graph.edges:
        lap[a, b] = lap[b, a] = -1.0
    lap -= np.diag(lap.sum(axis=1))
    return lap


def limit(a, b, k, lap, leaders, x):
    """The followers' fixed point with the leaders standing at x[leaders]:
    (I − A) x_i + BK Σ_j (x_i − x_j) = 0 for every follower, solved densely."""
    n, dim = x.shape
    followers = [i for i in range(n) if i not in leaders]
    bk = np.outer(b, k)
    lf = lap[np.ix_(followers, followers)]
    m = np.kron(np.eye(len(followers)), np.eye(dim) - a) + np.kron(lf, bk)
    rhs = np.zeros((len(followers), dim))
    for r, i in enumerate(followers):
        for j in leaders:
            if lap[i, j] != 0:
                rhs[r] += bk @ x[j]
    xf = np.linalg.solve(m, rhs.reshape(-1)).reshape(len(followers), dim)
    out = x.copy()
    out[followers] = xf
    return out


def disagreement(x):
    return float(np.sqrt(((x - x.mean(axis=0)) ** 2).sum()))


def test_held_is_the_limit_numpy_computes(bins, tmp_path):
    a = np.array([[1.0, 1.0], [0.0, 1.0]])
    b = np.array([0.0, 1.0])
    checked = 0
    for seed in range(1, 40):
        leaders = [seed % N, (3 * seed + 5) % N]
        if leaders[0] == leaders[1]:
            continue
        path = tmp_path / f"held-{seed}.toml"
        path.write_text(scenario(seed, leaders, 0.05))
        out = tmp_path / f"run-{seed}"
        run_cli(bins, "coordinator", "simulate", path, "--out", out)
        run = gs.read_run(out)
        k = np.array(run.plan["k"])
        lap = laplacian(run.graph)
        followers = [i for i in range(N) if i not in leaders]
        lbar = lap[np.ix_(followers, followers)]
        rho = max(
            max(abs(np.linalg.eigvals(a - lam * np.outer(b, k)))) for lam in np.linalg.eigvalsh(lbar)
        )
        if rho >= 0.99:
            continue  # the followers would not settle within the run
        checked += 1
        star = limit(a, b, k, lap, leaders, run.states[-1])
        d_star = disagreement(star)
        verdict = run.summary["verdict"]
        assert verdict["verdict"] == "held", (seed, verdict)
        assert abs(verdict["disagreement"] - d_star) <= 1e-3 * d_star, (seed, verdict, d_star)
        # Far above round-off at this scale, and a millionfold below where D
        # began: the fall a test against the regime's start took for consensus.
        assert d_star > 1e-10 * SCALE
        assert run.disagreement[-1] < 1e-6 * run.disagreement[:50].max()
        if checked == 3:
            break
    assert checked == 3, "too few cases whose grounded loop settles"
