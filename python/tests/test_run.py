"""read_run on run directories the test makes with the project's coordinator."""

import json
import re
import shutil

import numpy as np
import pytest
from conftest import run_cli

import grounding_swarm as gs

FORMATION = """
name = "py-formation"
steps = 120

[graph]
n = 8
d = 3
seed = 5

[dynamics]
a = [[1.0, 1.0], [0.0, 1.0]]
b = [0.0, 1.0]

[initial]
seed = 3
scale = 2.0

[formation]
offsets = [[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [3.0, 0.0], [4.0, 0.0], [5.0, 0.0], [6.0, 0.0], [7.0, 0.0]]
"""


@pytest.fixture(scope="module")
def story(bins, root, tmp_path_factory):
    """The section 6.3 story as the reference simulator writes it."""
    out = tmp_path_factory.mktemp("runs") / "section-6-3"
    run_cli(bins, "coordinator", "simulate", root / "scenarios" / "section-6-3.toml", "--out", out)
    return out


def recomputed_disagreement(run):
    e = run.states - run.offsets[None]
    return np.sqrt(((e - e.mean(axis=1, keepdims=True)) ** 2).sum(axis=(1, 2)))


def test_a_run_reads_into_numpy(story):
    run = gs.read_run(story)
    summary = json.loads((story / "summary.json").read_text())
    steps = summary["steps_completed"] + 1  # x(0) .. x(steps)
    assert run.states.shape == (steps, 20, 2)
    assert run.disagreement.shape == (steps,)
    assert np.array_equal(run.steps, np.arange(steps))
    assert run.n == 20 and run.dim == 2 and run.name == "section-6-3"
    assert run.notes == []
    d = recomputed_disagreement(run)
    assert np.max(np.abs(d - run.disagreement) / np.maximum(1.0, run.disagreement)) <= 1e-9
    assert np.allclose(np.sqrt((run.deviation() ** 2).sum(axis=(1, 2))), run.disagreement, rtol=1e-9, atol=1e-9)
    lines = (story / "events.jsonl").read_text().splitlines()
    assert run.events == [json.loads(x) for x in lines] and len(lines) >= 3
    assert [e["event"] for e in run.events_of("countermeasure")] == ["countermeasure"]
    assert run.attacks == [json.loads(x) for x in (story / "attacks.jsonl").read_text().splitlines()]
    assert run.summary == summary
    assert run.plan == json.loads((story / "plan.json").read_text())
    assert run.graph == gs.random_regular(20, 6, seed=1051)
    assert run.scenario["graph"]["seed"] == 1051
    # Every state as written: the shortest decimal that reads back to the same bits.
    first = (story / "trajectories.csv").read_text().splitlines()[1].split(",")
    assert run.states[0, 0, 0] == float(first[2]) and repr(float(first[2])) == first[2]


def test_a_formation_run_measures_disagreement_after_its_offsets(bins, tmp_path):
    scenario = tmp_path / "formation.toml"
    scenario.write_text(FORMATION)
    out = tmp_path / "formation"
    run_cli(bins, "coordinator", "simulate", scenario, "--out", out)
    run = gs.read_run(out)
    assert run.offsets.shape == (8, 2) and run.offsets[3, 0] == 3.0
    assert np.max(np.abs(recomputed_disagreement(run) - run.disagreement)) <= 1e-9 * max(1.0, run.disagreement.max())
    # Without the offsets the agents do not agree: they hold the formation.
    raw = run.states - run.states.mean(axis=1, keepdims=True)
    assert np.sqrt((raw[-1] ** 2).sum()) > 1.0 > run.disagreement[-1]


def test_a_run_as_a_pandas_frame(story):
    import pandas as pd
    run = gs.read_run(story)
    frame = run.to_pandas()
    assert isinstance(frame, pd.DataFrame)
    assert list(frame.columns) == ["step", "agent", "x1", "x2", "disagreement"]
    assert len(frame) == run.states.size // run.dim
    row = frame[(frame.step == 60) & (frame.agent == 3)].iloc[0]
    assert row.x2 == run.states[60, 3, 1] and row.disagreement == run.disagreement[60]


def test_a_run_cut_short_is_read_as_far_as_it_got(story, tmp_path):
    cut = tmp_path / "cut"
    shutil.copytree(story, cut)
    (cut / "summary.json").unlink()
    text = (cut / "trajectories.csv").read_text()
    lines = text.splitlines(keepends=True)
    # 100 whole steps, 7 agents of the next, and half a line.
    keep = 1 + 100 * 20 + 7
    (cut / "trajectories.csv").write_text("".join(lines[:keep]) + lines[keep][:9])
    run = gs.read_run(cut)
    assert run.summary is None
    assert run.states.shape == (100, 20, 2)
    assert len(run.disagreement) == 100
    assert any("half-written" in n for n in run.notes) and any("summary.json" in n for n in run.notes)
    assert np.array_equal(run.states, gs.read_run(story).states[:100])


def test_bad_run_directories_are_named(story, tmp_path):
    with pytest.raises(ValueError, match="no such directory"):
        gs.read_run(tmp_path / "nothing")
    newer = tmp_path / "newer"
    shutil.copytree(story, newer)
    s = json.loads((newer / "summary.json").read_text())
    s["format"] = gs.FORMAT_VERSION + 1
    (newer / "summary.json").write_text(json.dumps(s))
    with pytest.raises(ValueError, match=rf"summary.json: format {gs.FORMAT_VERSION + 1} is newer than this reader"):
        gs.read_run(newer)
    shuffled = tmp_path / "shuffled"
    shutil.copytree(story, shuffled)
    lines = (shuffled / "trajectories.csv").read_text().splitlines(keepends=True)
    lines[5], lines[6] = lines[6], lines[5]
    (shuffled / "trajectories.csv").write_text("".join(lines))
    with pytest.raises(ValueError, match=r"trajectories.csv, line 6: expected step 0, agent 4; found step 0, agent 5"):
        gs.read_run(shuffled)
    garbled = tmp_path / "garbled"
    shutil.copytree(story, garbled)
    for name, text, says in [
        ("plan.json", "{", "plan.json: Expecting"),
        ("plan.json", "[]", "plan.json: a JSON object expected"),
        ("plan.json", '{"name": "x", "dim": 2}', "plan.json: not a plan (no 'n_agents')"),
        ("summary.json", "[1]", "summary.json: a JSON object expected"),
        ("summary.json", '{"format": "2"}', "summary.json: not a summary"),
        ("graph.json", "{", "graph.json: graph file"),
        ("events.jsonl", "[1]\n", "events.jsonl, line 1: a JSON object expected"),
        ("trajectories.csv", "step,agent,x1,x2\n0,0,\xff\n", "trajectories.csv: not UTF-8"),
    ]:
        keep = (garbled / name).read_bytes()
        (garbled / name).write_bytes(text.encode("latin-1"))
        with pytest.raises(ValueError, match=re.escape(says)):
            gs.read_run(garbled)
        (garbled / name).write_bytes(keep)
    gs.read_run(garbled)  # whole again
    (garbled / "plan.json").unlink()
    with pytest.raises(ValueError, match="plan.json: missing"):
        gs.read_run(garbled)


def test_the_readers_facts_are_rundirs(root):
    """FORMAT_VERSION and the file names, against the rundir crate's source."""
    summary_rs = (root / "rundir" / "src" / "summary.rs").read_text()
    assert re.search(rf"pub const FORMAT_VERSION: u32 = {gs.FORMAT_VERSION};", summary_rs)
    files_rs = (root / "rundir" / "src" / "files.rs").read_text()
    from grounding_swarm import run as r

    for const in ["SCENARIO", "PLAN", "GRAPH", "TRAJECTORIES", "DISAGREEMENT", "EVENTS", "ATTACKS", "SUMMARY"]:
        assert f'pub const {const}: &str = "{getattr(r, const)}";' in files_rs, const


def test_the_readme_example_runs(bins, root, tmp_path, monkeypatch):
    """The README's Python example, as written, on a run made where it looks."""
    readme = (root / "README.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", readme, flags=re.S)
    assert len(blocks) == 1, "the README has one Python example"
    example = blocks[0]
    assert len(example.strip().splitlines()) <= 14
    path = re.search(r'read_run\("([^"]+)"\)', example).group(1)
    out = tmp_path / path
    run_cli(bins, "coordinator", "simulate", "--out", out)  # the default scenario, as demo.sh runs
    monkeypatch.chdir(tmp_path)
    import matplotlib

    matplotlib.use("Agg")
    import contextlib
    import io

    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        exec(compile(example, "README.md", "exec"), {})
    # It drew D(k) and recomputed delta-bar after the defender's grounding.
    pngs = list(tmp_path.rglob("*.png"))
    assert pngs and all(p.stat().st_size > 10_000 for p in pngs), pngs
    cm = gs.read_run(out).events_of("countermeasure")[0]
    assert f"{cm['delta']:.6f}" in printed.getvalue(), printed.getvalue()
