"""Reading a run directory (``coordinator run`` / ``coordinator simulate
--out DIR``) into numpy: plain Python over numpy (only the graph goes through
the extension's parser).

The layout is the ``rundir`` crate's (its ``files`` module names every file,
its ``summary`` module the JSON types); ``FORMAT_VERSION`` and the file names
here are checked against it by the project's tests. A run cut short (a killed
coordinator) is read as far as it got: a last line or step left half-written
is dropped and said in ``Run.notes``.
"""

import json
import os
import warnings

import numpy as np

try:  # Python 3.11+
    import tomllib as _toml
except ModuleNotFoundError:  # pragma: no cover - older Pythons install tomli
    import tomli as _toml

__all__ = ["FORMAT_VERSION", "Run", "read_run"]

#: The newest ``summary.json`` layout this reader knows (rundir's FORMAT_VERSION).
FORMAT_VERSION = 5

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
        try:
            self.name = str(self.plan["name"])
            self.n = _count(self.plan["n_agents"])
            self.dim = _count(self.plan["dim"])
        except (TypeError, KeyError, ValueError) as e:
            raise ValueError(f"{self._file(PLAN)}: not a plan ({_why(e)})") from None
        self.summary = self._json(SUMMARY, required=False)
        if self.summary is not None:
            version = self.summary.get("format", 0) if isinstance(self.summary, dict) else None
            if not isinstance(version, int) or isinstance(version, bool):
                raise ValueError(f"{self._file(SUMMARY)}: not a summary (its format is {version!r})")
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
        try:
            self.graph = Graph.parse(self._text(GRAPH))
        except ValueError as e:
            raise ValueError(f"{self._file(GRAPH)}: {e}") from None
        if self.graph.n != self.n:
            raise ValueError(f"{self._file(GRAPH)}: {self.graph.n} nodes, plan.json has {self.n} agents")
        self.offsets = self._offsets()
        self.states = self._trajectories()
        d = self._table(DISAGREEMENT, 2)
        self.disagreement = d[:, 1].copy() if len(d) else np.zeros(0)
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
        except UnicodeDecodeError as e:
            raise ValueError(f"{self._file(name)}: not UTF-8 text ({e})") from None

    def _json(self, name, required=True):
        text = self._text(name, required)
        if text is None:
            return None
        try:
            value = json.loads(text)
        except json.JSONDecodeError as e:
            raise ValueError(f"{self._file(name)}: {e}") from None
        if not isinstance(value, dict):
            raise ValueError(f"{self._file(name)}: a JSON object expected, found {type(value).__name__}")
        return value

    def _jsonl(self, name):
        path = self._file(name)
        if not os.path.exists(path):
            self.notes.append(f"no {name}")
            return []
        out = []
        for i, line in enumerate(self._lines(name)):
            if line.strip():
                try:
                    value = json.loads(line)
                except json.JSONDecodeError as e:
                    raise ValueError(f"{path}, line {i + 1}: {e}") from None
                if not isinstance(value, dict):
                    raise ValueError(f"{path}, line {i + 1}: a JSON object expected")
                out.append(value)
        return out

    def _lines(self, name):
        """The file's complete lines, streamed; a last line without its newline
        (a write cut short) is dropped and said in ``notes``."""
        path = self._file(name)
        try:
            with open(path, encoding="utf-8", newline="") as f:
                held = None
                for line in f:
                    if held is not None:
                        yield held
                    held = line
                if held is not None:
                    if held.endswith("\n"):
                        yield held
                    else:
                        self.notes.append(f"{name}: a last line left half-written was dropped")
        except FileNotFoundError:
            raise ValueError(f"{path}: missing; {self.path} is not a complete run directory") from None
        except UnicodeDecodeError as e:
            raise ValueError(f"{path}: not UTF-8 text ({e})") from None

    def _table(self, name, columns):
        """A CSV file with a header line, as a float array (rows x columns),
        parsed as it is read (a long run's file is never held whole)."""
        lines = self._lines(name)
        header = next(lines, None)
        if header is None:
            raise ValueError(f"{self._file(name)}: empty (no header)")
        fields = header.rstrip("\r\n").split(",")
        if len(fields) != columns:
            raise ValueError(
                f"{self._file(name)}: header {header.rstrip()!r} has {len(fields)} columns, expected {columns}"
            )
        try:
            with warnings.catch_warnings():
                # A header alone (a run stopped before its first step) is no data, not a fault.
                warnings.filterwarnings("ignore", message=".*input contained no data")
                table = np.loadtxt(lines, delimiter=",", ndmin=2, dtype=float)
        except ValueError as e:
            raise ValueError(f"{self._file(name)}: {e}") from None
        if table.size == 0:
            return np.zeros((0, columns))
        if table.shape[1] != columns:
            raise ValueError(f"{self._file(name)}: rows of {table.shape[1]} fields, expected {columns}")
        return table

    def _offsets(self):
        formation = self.scenario.get("formation", {})
        offsets = formation.get("offsets") if isinstance(formation, dict) else None
        if offsets is None:
            return np.zeros((self.n, self.dim))
        try:
            h = np.asarray(offsets, dtype=float)
        except (TypeError, ValueError) as e:
            raise ValueError(f"{self._file(SCENARIO)}: formation.offsets: {e}") from None
        if h.shape != (self.n, self.dim):
            raise ValueError(
                f"{self._file(SCENARIO)}: formation.offsets is {h.shape}, expected {(self.n, self.dim)}"
            )
        return h

    def _trajectories(self):
        t = self._table(TRAJECTORIES, 2 + self.dim)
        whole = len(t) // self.n
        if whole * self.n != len(t):
            self.notes.append(f"{TRAJECTORIES}: a last step left half-written was dropped")
            t = t[: whole * self.n]
        step = t[:, 0].astype(np.int64)
        agent = t[:, 1].astype(np.int64)
        want_step = np.repeat(np.arange(whole), self.n)
        want_agent = np.tile(np.arange(self.n), whole)
        wrong = (step != want_step) | (agent != want_agent)
        if wrong.any():
            bad = int(np.flatnonzero(wrong)[0])
            raise ValueError(
                f"{self._file(TRAJECTORIES)}, line {bad + 2}: expected step {bad // self.n}, "
                f"agent {bad % self.n}; found step {step[bad]}, agent {agent[bad]}"
            )
        return t[:, 2:].reshape(whole, self.n, self.dim).copy()


def _count(v):
    if isinstance(v, bool) or not isinstance(v, int) or v < 1:
        raise ValueError(f"{v!r} is not a positive count")
    return v


def _why(e):
    return f"no {e}" if isinstance(e, KeyError) else str(e)


def read_run(path):
    """Reads the run directory at ``path`` (see :class:`Run`)."""
    return Run(path)
