"""Reading a run directory (``coordinator run`` / ``coordinator simulate
--out DIR``) into numpy: plain Python, no extension needed.

The layout is the ``rundir`` crate's (its ``files`` module names every file,
its ``summary`` module the JSON types); ``FORMAT_VERSION`` and the file names
here are checked against it by the project's tests. A run cut short (a killed
coordinator) is read as far as it got: a last line or step left half-written
is dropped and said in ``Run.notes``.
"""

import json
import os

import numpy as np

try:  # Python 3.11+
    import tomllib as _toml
except ModuleNotFoundError:  # pragma: no cover - older Pythons install tomli
    import tomli as _toml

__all__ = ["FORMAT_VERSION", "Run", "read_run"]

#: The newest ``summary.json`` layout this reader knows (rundir's FORMAT_VERSION).
FORMAT_VERSION = 3

SCENARIO = "scenario.toml"
PLAN = "plan.json"
GRAPH = "graph.json"
TRAJECTORIES = "trajectories.csv"
DISAGREEMENT = "disagreement.csv"
EVENTS = "events.jsonl"
ATTACKS = "attacks.jsonl"
SUMMARY = "summary.json"


class Run:
    """One run directory, read.

    Attributes:
        path: the directory.
        name, n, dim: the swarm's name, N and the state dimension.
        steps: the recorded steps k (numpy int array, 0, 1, ...).
        states: ``states[k, i, c]``, component c of agent i at step k.
        disagreement: D(k) as recorded (the norm of the agents' deviation
            from their mean, after formation offsets).
        offsets: the formation offsets h_i (N x dim; zeros without a formation).
        graph: the communication graph (:class:`grounding_swarm.Graph`).
        events: the defender's events (``events.jsonl``), as dicts.
        attacks: the attack orders the agents applied (``attacks.jsonl``).
        summary: ``summary.json`` as a dict, or None for a run cut short.
        plan: ``plan.json`` as a dict (K, its source, the policy, ...).
        scenario: the scenario as run, as a dict; ``scenario_text`` its TOML.
        notes: what the reader dropped or could not find, if anything.
    """

    def __init__(self, path):
        from . import Graph  # the extension type; imported here to avoid a cycle

        self.path = os.fspath(path)
        self.notes = []
        if not os.path.isdir(self.path):
            raise ValueError(f"{self.path}: not a run directory (no such directory)")
        self.plan = self._json(PLAN)
        self.name = self.plan["name"]
        self.n = int(self.plan["n_agents"])
        self.dim = int(self.plan["dim"])
        self.summary = self._json(SUMMARY, required=False)
        if self.summary is not None:
            version = self.summary.get("format", 1)
            if version > FORMAT_VERSION:
                raise ValueError(
                    f"{self._file(SUMMARY)}: format {version} is newer than this reader "
                    f"(format {FORMAT_VERSION}); update grounding_swarm"
                )
        else:
            self.notes.append(f"no {SUMMARY}: the run did not finish")
        self.scenario_text = self._text(SCENARIO)
        try:
            self.scenario = _toml.loads(self.scenario_text)
        except _toml.TOMLDecodeError as e:
            raise ValueError(f"{self._file(SCENARIO)}: {e}") from None
        self.graph = Graph.parse(self._text(GRAPH))
        if self.graph.n != self.n:
            raise ValueError(f"{self._file(GRAPH)}: {self.graph.n} nodes, plan.json has {self.n} agents")
        offsets = self.scenario.get("formation", {}).get("offsets")
        self.offsets = (
            np.zeros((self.n, self.dim)) if offsets is None else np.asarray(offsets, dtype=float)
        )
        if self.offsets.shape != (self.n, self.dim):
            raise ValueError(
                f"{self._file(SCENARIO)}: formation.offsets is {self.offsets.shape}, expected {(self.n, self.dim)}"
            )
        self.states = self._trajectories()
        d = self._table(DISAGREEMENT, 2)
        self.disagreement = d[:, 1] if len(d) else np.zeros(0)
        k = min(len(self.states), len(self.disagreement))
        if k < max(len(self.states), len(self.disagreement)):
            self.notes.append(
                f"{len(self.states)} steps of states and {len(self.disagreement)} of D(k): {k} kept"
            )
        self.states = self.states[:k]
        self.disagreement = self.disagreement[:k]
        steps = d[:k, 0].astype(np.int64)
        if not np.array_equal(steps, np.arange(k)):
            raise ValueError(f"{self._file(DISAGREEMENT)}: steps are not 0, 1, 2, ...")
        self.steps = steps
        self.events = self._jsonl(EVENTS)
        self.attacks = self._jsonl(ATTACKS)

    def __repr__(self):
        return f"Run({self.path!r}: {self.name}, N = {self.n}, {len(self.steps)} steps)"

    def deviation(self):
        """e_i(k) − ē(k) with e_i = x_i − h_i: each agent's deviation from the
        agents' mean (``states.shape``); D(k) is its norm over i and c."""
        e = self.states - self.offsets[None, :, :]
        return e - e.mean(axis=1, keepdims=True)

    def events_of(self, kind):
        """The events of one kind ("identified", "consensus-loss",
        "countermeasure", ...)."""
        return [e for e in self.events if e.get("event") == kind]

    def to_pandas(self):
        """The states as a long pandas DataFrame: step, agent, x1, ..., plus D."""
        try:
            import pandas as pd
        except ModuleNotFoundError:
            raise ImportError("Run.to_pandas needs pandas (pip install pandas)") from None
        k, n, dim = self.states.shape
        frame = pd.DataFrame(
            {
                "step": np.repeat(self.steps, n),
                "agent": np.tile(np.arange(n), k),
                **{f"x{c + 1}": self.states[:, :, c].ravel() for c in range(dim)},
            }
        )
        frame["disagreement"] = np.repeat(self.disagreement, n)
        return frame

    # --- files -----------------------------------------------------------

    def _file(self, name):
        return os.path.join(self.path, name)

    def _text(self, name, required=True):
        try:
            with open(self._file(name), encoding="utf-8") as f:
                return f.read()
        except FileNotFoundError:
            if required:
                raise ValueError(f"{self._file(name)}: missing; {self.path} is not a complete run directory") from None
            return None

    def _json(self, name, required=True):
        text = self._text(name, required)
        if text is None:
            return None
        try:
            return json.loads(text)
        except json.JSONDecodeError as e:
            raise ValueError(f"{self._file(name)}: {e}") from None

    def _jsonl(self, name):
        text = self._text(name, required=False)
        if text is None:
            self.notes.append(f"no {name}")
            return []
        out = []
        for i, line in enumerate(self._complete_lines(name, text)):
            if line.strip():
                try:
                    out.append(json.loads(line))
                except json.JSONDecodeError as e:
                    raise ValueError(f"{self._file(name)}, line {i + 1}: {e}") from None
        return out

    def _complete_lines(self, name, text):
        lines = text.split("\n")
        if lines[-1] != "":
            self.notes.append(f"{name}: a last line left half-written was dropped")
        return lines[:-1]

    def _table(self, name, columns):
        """A CSV file with a header line, as a float array (rows x columns)."""
        lines = self._complete_lines(name, self._text(name))
        if not lines:
            raise ValueError(f"{self._file(name)}: empty (no header)")
        header = lines[0].split(",")
        if len(header) != columns:
            raise ValueError(
                f"{self._file(name)}: header {lines[0]!r} has {len(header)} columns, expected {columns}"
            )
        body = lines[1:]
        if not body:
            return np.zeros((0, columns))
        try:
            table = np.loadtxt(body, delimiter=",", ndmin=2, dtype=float)
        except ValueError as e:
            raise ValueError(f"{self._file(name)}: {e}") from None
        if table.shape[1] != columns:
            raise ValueError(f"{self._file(name)}: rows of {table.shape[1]} fields, expected {columns}")
        return table

    def _trajectories(self):
        t = self._table(TRAJECTORIES, 2 + self.dim)
        whole = len(t) // self.n
        if whole * self.n != len(t):
            self.notes.append(f"{TRAJECTORIES}: a last step left half-written was dropped")
            t = t[: whole * self.n]
        step = t[:, 0].astype(np.int64)
        agent = t[:, 1].astype(np.int64)
        if not (
            np.array_equal(step, np.repeat(np.arange(whole), self.n))
            and np.array_equal(agent, np.tile(np.arange(self.n), whole))
        ):
            bad = int(
                np.flatnonzero(
                    (step != np.repeat(np.arange(whole), self.n)) | (agent != np.tile(np.arange(self.n), whole))
                )[0]
            )
            raise ValueError(
                f"{self._file(TRAJECTORIES)}, line {bad + 2}: expected step {bad // self.n}, "
                f"agent {bad % self.n}; found step {step[bad]}, agent {agent[bad]}"
            )
        return t[:, 2:].reshape(whole, self.n, self.dim)


def read_run(path):
    """Reads the run directory at ``path`` (see :class:`Run`)."""
    return Run(path)
