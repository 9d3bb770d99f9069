"""Speed of the Python package, printed (a benchmark, not a test).

    python python/benches/speed.py [--topology target/release/topology] [--wheel dist/x.whl] [--repeat 3]

Prints: analyze at N = 20 with a design and the countermeasure (ms per call);
analyze of a random 6-regular graph at N = 100,000 from Python against the
topology command line on the same graph (alternated run for run, pairs
printed); random_regular(100000, 6) against networkx.random_regular_graph; the
wheel's size.
"""

import argparse
import os
import subprocess
import tempfile
import time
from pathlib import Path

import grounding_swarm as gs

A, B = [[1.07, 1.0], [0.0, 1.0]], [0.0, 1.0]


def seconds(f):
    t = time.perf_counter()
    f()
    return time.perf_counter() - t


def main():
    root = Path(__file__).resolve().parents[2]
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--topology", default=str(root / "target" / "release" / "topology"))
    p.add_argument("--wheel", help="the wheel file whose size to print")
    p.add_argument("--repeat", type=int, default=3)
    args = p.parse_args()

    g20 = gs.random_regular(20, 6, seed=1051)
    r = gs.analyze(g20, a=A, b=B, ground=[0])
    assert r["countermeasure"]["added"] and r["gain"]["design"], "a design and a countermeasure"
    calls = 200
    for _ in range(args.repeat):
        t = seconds(lambda: [gs.analyze(g20, a=A, b=B, ground=[0]) for _ in range(calls)])
        print(f"analyze N = 20 with design and countermeasure: {1e3 * t / calls:.3f} ms per call")

    with tempfile.TemporaryDirectory() as tmp:
        t_gen = seconds(lambda: None)
        big = None

        def draw():
            nonlocal big
            big = gs.random_regular(100_000, 6, seed=1)

        t_gen = seconds(draw)
        path = os.path.join(tmp, "g.json")
        with open(path, "w") as f:
            f.write(big.to_json())
        cli = [args.topology, "analyze", "--graph", path, "--ground", "0", "--json"]
        for _ in range(args.repeat):
            t_cli = seconds(lambda: subprocess.run(cli, check=True, capture_output=True))
            t_py = seconds(lambda: gs.analyze(big, ground=[0]))
            print(
                f"analyze N = 100,000, 6-regular, ground 0: topology CLI {t_cli:.2f} s, "
                f"Python {t_py:.2f} s (ratio {t_py / t_cli:.2f})"
            )
        print(f"random_regular(100000, 6): {t_gen:.3f} s", end="")
        for _ in range(args.repeat - 1):
            print(f", {seconds(lambda: gs.random_regular(100_000, 6, seed=2)):.3f} s", end="")
        print()
    try:
        import networkx as nx

        t_nx = seconds(lambda: nx.random_regular_graph(6, 100_000, seed=1))
        print(f"networkx.random_regular_graph(6, 100000): {t_nx:.2f} s")
    except ModuleNotFoundError:
        print("networkx.random_regular_graph: networkx not installed")
    if args.wheel:
        print(f"wheel {os.path.basename(args.wheel)}: {os.path.getsize(args.wheel) / 1e6:.2f} MB")


if __name__ == "__main__":
    main()
