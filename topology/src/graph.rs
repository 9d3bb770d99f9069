//! Undirected simple graphs with 0-based node ids, their file formats, and the
//! checks every other module relies on (simple, in range, connected).
//!
//! The project's file format, everywhere it writes one: `{"n": N, "edges":
//! [[i, j], ...]}`. [`Graph::parse`] also reads the formats of the tools people
//! already use: networkx's node-link JSON (`networkx.node_link_data`, with
//! `edges` or the older `links`) and plain edge lists (`networkx.write_edgelist`:
//! one `i j` per line).

use crate::error::{Error, Result};
use serde::{Deserialize, Serialize};

/// An undirected simple graph. Edges are stored with `i < j`, sorted, and every
/// adjacency list is ascending — the order in which the consensus law sums
/// neighbours.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct Graph {
    n: usize,
    edges: Vec<(usize, usize)>,
    adj: Vec<Vec<usize>>,
}

/// The on-disk form of a graph.
#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct GraphFile {
    n: usize,
    edges: Vec<[usize; 2]>,
}

/// networkx's node-link JSON, as much of it as a graph here needs.
#[derive(Debug, Deserialize)]
struct NodeLink {
    #[serde(default)]
    directed: bool,
    #[serde(default)]
    multigraph: bool,
    nodes: Vec<NodeLinkNode>,
    /// `edges` since networkx 3.6, `links` before.
    #[serde(alias = "links")]
    edges: Vec<NodeLinkEdge>,
}

#[derive(Debug, Deserialize)]
struct NodeLinkNode {
    id: serde_json::Value,
}

#[derive(Debug, Deserialize)]
struct NodeLinkEdge {
    source: serde_json::Value,
    target: serde_json::Value,
}

/// Whether a JSON object's text has the key `key` (a cheap look, before a
/// full parse decides).
fn has_key(text: &str, key: &str) -> bool {
    text.contains(&format!("\"{key}\""))
}

/// The most bytes read from a graph file: a random 6-regular graph of
/// [`MAX_NODES`] nodes fits with room to spare; more is refused before it is
/// read whole (a device such as /dev/zero never ends).
pub const MAX_GRAPH_FILE: u64 = 1 << 30;

/// The largest graph any function here builds: a hundred times the largest the
/// analysis is measured at (N = 100,000), and far below what memory holds. A
/// larger `n` (a typo, a fuzzed file) is refused before anything is allocated.
pub const MAX_NODES: usize = 10_000_000;

/// The most edges any function here builds (a random 6-regular graph of
/// [`MAX_NODES`] has 3·10⁷).
pub const MAX_EDGES: usize = 100_000_000;

/// Refuses `n` above [`MAX_NODES`].
pub fn check_size(n: usize) -> Result<()> {
    if n > MAX_NODES {
        return Err(Error::TooManyNodes { n, max: MAX_NODES });
    }
    Ok(())
}

/// Refuses a graph of `n` nodes and `edges` edges (possibly overflowing, as
/// `None`) beyond [`MAX_NODES`] or [`MAX_EDGES`], before it is built.
pub fn check_sizes(n: usize, edges: Option<usize>) -> Result<()> {
    check_size(n)?;
    match edges {
        Some(e) if e <= MAX_EDGES => Ok(()),
        _ => Err(Error::InvalidArgument(format!(
            "a graph of {n} nodes with that many edges is larger than this tool takes \
             ({MAX_EDGES} edges)"
        ))),
    }
}

impl Graph {
    /// Builds a graph from an edge list, rejecting self-loops, duplicate edges and
    /// ids ≥ n with an error that names the edge.
    pub fn from_edges(n: usize, edges: &[(usize, usize)]) -> Result<Self> {
        check_sizes(n, Some(edges.len()))?;
        let mut adj = vec![Vec::new(); n];
        let mut norm = Vec::with_capacity(edges.len());
        for &(i, j) in edges {
            if i >= n || j >= n {
                return Err(Error::NodeOutOfRange { i, j, n });
            }
            if i == j {
                return Err(Error::SelfLoop(i));
            }
            norm.push((i.min(j), i.max(j)));
        }
        norm.sort_unstable();
        if let Some(w) = norm.windows(2).find(|w| w[0] == w[1]) {
            return Err(Error::DuplicateEdge(w[0].0, w[0].1));
        }
        for &(i, j) in &norm {
            adj[i].push(j);
            adj[j].push(i);
        }
        for a in &mut adj {
            a.sort_unstable();
        }
        Ok(Graph {
            n,
            edges: norm,
            adj,
        })
    }

    /// Parses a graph in any format this project reads, told apart by its
    /// content: the project's JSON (`{"n", "edges"}`), networkx's node-link
    /// JSON (an object with `nodes`), or an edge list (anything else).
    pub fn parse(text: &str) -> Result<Self> {
        let t = text.trim_start();
        if !t.starts_with('{') {
            return Self::from_edge_list(text);
        }
        match Self::from_json(text) {
            Err(Error::GraphFormat(_)) if has_key(t, "nodes") => Self::from_node_link(text),
            other => other,
        }
    }

    /// Parses networkx's node-link JSON (`networkx.node_link_data(G)`): an
    /// undirected, simple graph. Node ids 0..n−1 (in any order) are kept; any
    /// other ids (strings, or numbers that are not 0..n−1) are numbered in the
    /// order of `nodes`. Node and edge attributes are ignored.
    pub fn from_node_link(text: &str) -> Result<Self> {
        let f: NodeLink = serde_json::from_str(text)
            .map_err(|e| Error::GraphFormat(format!("node-link JSON: {e}")))?;
        if f.directed {
            return Err(Error::GraphFormat(
                "node-link JSON: \"directed\": true; the consensus law runs on undirected graphs"
                    .into(),
            ));
        }
        if f.multigraph {
            return Err(Error::GraphFormat(
                "node-link JSON: \"multigraph\": true; a graph here has at most one edge per pair"
                    .into(),
            ));
        }
        let n = f.nodes.len();
        check_sizes(n, Some(f.edges.len()))?;
        let ints: Option<Vec<usize>> = f
            .nodes
            .iter()
            .map(|v| v.id.as_u64().and_then(|i| usize::try_from(i).ok()))
            .collect();
        let identity = ints.as_ref().is_some_and(|ids| {
            let mut seen = vec![false; n];
            ids.iter()
                .all(|&i| i < n && !std::mem::replace(&mut seen[i], true))
        });
        let mut index = std::collections::HashMap::with_capacity(n);
        for (k, v) in f.nodes.iter().enumerate() {
            let key = v.id.to_string();
            let id = match (&ints, identity) {
                (Some(ids), true) => ids[k],
                _ => k,
            };
            if index.insert(key.clone(), id).is_some() {
                return Err(Error::GraphFormat(format!(
                    "node-link JSON: node {key} is listed twice"
                )));
            }
        }
        let id_of = |v: &serde_json::Value| {
            index.get(&v.to_string()).copied().ok_or_else(|| {
                Error::GraphFormat(format!(
                    "node-link JSON: an edge names node {v}, which is not in \"nodes\""
                ))
            })
        };
        let edges = f
            .edges
            .iter()
            .map(|e| Ok((id_of(&e.source)?, id_of(&e.target)?)))
            .collect::<Result<Vec<_>>>()?;
        Graph::from_edges(n, &edges)
    }

    /// Parses an edge list: one edge `i j` per line (spaces, tabs or a comma
    /// between), `#` starting a comment, blank lines ignored, and networkx's
    /// empty attribute dict `{}` after an edge allowed (anything else after it —
    /// a weight — is refused: edges here carry none). N is the largest id + 1.
    pub fn from_edge_list(text: &str) -> Result<Self> {
        let mut edges = Vec::new();
        let mut n = 0usize;
        for (k, raw) in text.lines().enumerate() {
            let line = raw.split('#').next().unwrap_or("").trim();
            if line.is_empty() {
                continue;
            }
            let bad = |why: &str| {
                Error::GraphFormat(format!("edge list, line {}: {why}: {raw:?}", k + 1))
            };
            let mut fields = line
                .split(|c: char| c.is_whitespace() || c == ',')
                .filter(|f| !f.is_empty());
            let mut id = || -> Result<usize> {
                fields
                    .next()
                    .ok_or_else(|| bad("an edge needs two node ids"))?
                    .parse::<usize>()
                    .map_err(|_| bad("a node id is a non-negative integer"))
            };
            let (i, j) = (id()?, id()?);
            let rest: String = fields.collect::<Vec<_>>().join("");
            if !(rest.is_empty() || rest == "{}") {
                return Err(bad(
                    "only 'i j' per line (edges here have no weight or attributes)",
                ));
            }
            if i.max(j) >= MAX_NODES {
                return Err(Error::TooManyNodes {
                    n: i.max(j) + 1,
                    max: MAX_NODES,
                });
            }
            n = n.max(i.max(j) + 1);
            edges.push((i, j));
        }
        if edges.is_empty() {
            return Err(Error::GraphFormat("edge list: no edge in it".into()));
        }
        Graph::from_edges(n, &edges)
    }

    /// Parses the project's JSON file format.
    pub fn from_json(text: &str) -> Result<Self> {
        let f: GraphFile =
            serde_json::from_str(text).map_err(|e| Error::GraphFormat(e.to_string()))?;
        let edges: Vec<(usize, usize)> = f.edges.iter().map(|e| (e[0], e[1])).collect();
        Graph::from_edges(f.n, &edges)
    }

    /// Writes the JSON file format (one edge per line, so diffs stay readable).
    pub fn to_json(&self) -> String {
        let mut s = format!("{{\"n\": {}, \"edges\": [", self.n);
        for (k, (i, j)) in self.edges.iter().enumerate() {
            if k > 0 {
                s.push(',');
            }
            s.push_str(&format!("\n  [{i}, {j}]"));
        }
        s.push_str("\n]}\n");
        s
    }

    /// Number of nodes.
    pub fn n(&self) -> usize {
        self.n
    }

    /// Edges as `(i, j)` with `i < j`, sorted.
    pub fn edges(&self) -> &[(usize, usize)] {
        &self.edges
    }

    /// Neighbours of `v`, ascending.
    pub fn neighbors(&self, v: usize) -> &[usize] {
        &self.adj[v]
    }

    /// Degree of `v`.
    pub fn degree(&self, v: usize) -> usize {
        self.adj[v].len()
    }

    /// Largest degree (0 for an empty graph).
    pub fn max_degree(&self) -> usize {
        self.adj.iter().map(Vec::len).max().unwrap_or(0)
    }

    /// `Some(d)` when every node has degree d.
    pub fn regular_degree(&self) -> Option<usize> {
        let d = self.adj.first()?.len();
        self.adj.iter().all(|a| a.len() == d).then_some(d)
    }

    /// Whether `i` and `j` are adjacent.
    pub fn has_edge(&self, i: usize, j: usize) -> bool {
        i < self.n && self.adj[i].binary_search(&j).is_ok()
    }

    /// Checks that every node is reachable from node 0 (breadth-first search).
    /// A graph with one node is connected; with none it is an error.
    pub fn check_connected(&self) -> Result<()> {
        if self.n == 0 {
            return Err(Error::TooFewNodes {
                n: 0,
                min: 1,
                what: "a connected graph",
            });
        }
        let mut seen = vec![false; self.n];
        let mut queue = std::collections::VecDeque::from([0usize]);
        seen[0] = true;
        while let Some(v) = queue.pop_front() {
            for &w in &self.adj[v] {
                if !seen[w] {
                    seen[w] = true;
                    queue.push_back(w);
                }
            }
        }
        match seen.iter().position(|s| !s) {
            Some(unreached) => Err(Error::Disconnected { unreached }),
            None => Ok(()),
        }
    }

    /// The complement graph (every non-edge becomes an edge).
    pub fn complement(&self) -> Graph {
        let mut edges = Vec::new();
        for i in 0..self.n {
            for j in i + 1..self.n {
                if !self.has_edge(i, j) {
                    edges.push((i, j));
                }
            }
        }
        // Complement of a simple graph is simple: construction cannot fail.
        let adj = adjacency(self.n, &edges);
        Graph {
            n: self.n,
            edges,
            adj,
        }
    }
}

fn adjacency(n: usize, edges: &[(usize, usize)]) -> Vec<Vec<usize>> {
    let mut adj = vec![Vec::new(); n];
    for &(i, j) in edges {
        adj[i].push(j);
        adj[j].push(i);
    }
    for a in &mut adj {
        a.sort_unstable();
    }
    adj
}

/// A validated grounded node set: distinct ids below n, sorted, not all nodes.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize)]
pub struct GroundSet(Vec<usize>);

impl GroundSet {
    /// Validates `nodes` against a graph of `n` nodes.
    pub fn new(n: usize, nodes: &[usize]) -> Result<Self> {
        let mut v = nodes.to_vec();
        v.sort_unstable();
        if let Some(&bad) = v.iter().find(|&&x| x >= n) {
            return Err(Error::InvalidGroundSet(format!(
                "node {bad} does not exist (n = {n})"
            )));
        }
        if let Some(w) = v.windows(2).find(|w| w[0] == w[1]) {
            return Err(Error::InvalidGroundSet(format!(
                "node {} is listed twice",
                w[0]
            )));
        }
        if v.len() >= n {
            return Err(Error::InvalidGroundSet(format!(
                "grounding all {n} nodes leaves no follower"
            )));
        }
        Ok(GroundSet(v))
    }

    /// Parses `"6,10"` (empty string: the empty set).
    pub fn parse(n: usize, text: &str) -> Result<Self> {
        let mut nodes = Vec::new();
        for part in text.split(',').map(str::trim).filter(|p| !p.is_empty()) {
            let v = part
                .parse::<usize>()
                .map_err(|_| Error::InvalidGroundSet(format!("{part:?} is not a node id")))?;
            nodes.push(v);
        }
        GroundSet::new(n, &nodes)
    }

    /// The nodes, ascending.
    pub fn nodes(&self) -> &[usize] {
        &self.0
    }

    /// Whether `v` is grounded.
    pub fn contains(&self, v: usize) -> bool {
        self.0.binary_search(&v).is_ok()
    }

    /// Number of grounded nodes.
    pub fn len(&self) -> usize {
        self.0.len()
    }

    /// Whether no node is grounded.
    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }

    /// This set with `v` added (caller guarantees `v` is new and a follower remains).
    pub fn with(&self, v: usize) -> GroundSet {
        let mut s = self.0.clone();
        let pos = s.partition_point(|&x| x < v);
        s.insert(pos, v);
        GroundSet(s)
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn huge_graphs_are_refused_before_anything_is_allocated() {
        let e = Graph::from_json(r#"{"n": 1000000000000, "edges": []}"#).unwrap_err();
        assert!(matches!(e, Error::TooManyNodes { .. }), "{e}");
        assert!(crate::generate::complete(1_000_000).is_err());
        assert!(
            crate::generate::random_regular(1 << 40, 6, 1, crate::generate::RegularMethod::Auto)
                .is_err()
        );
        assert!(
            crate::generate::circulant(MAX_NODES, &[1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11]).is_err()
        );
    }

    use super::*;

    /// The 4-cycle 0-1-2-3-0, as networkx writes it.
    const NX_36: &str = r#"{"directed": false, "multigraph": false, "graph": {}, "nodes": [{"id": 0}, {"id": 1}, {"id": 2}, {"id": 3}], "edges": [{"source": 0, "target": 1}, {"source": 1, "target": 2}, {"source": 2, "target": 3}, {"source": 3, "target": 0}]}"#;

    #[test]
    fn reads_networkx_node_link_json_and_edge_lists() {
        let c4 = Graph::from_edges(4, &[(0, 1), (1, 2), (2, 3), (0, 3)]).unwrap();
        assert_eq!(Graph::parse(NX_36).unwrap(), c4);
        // networkx before 3.6 wrote `links`; node attributes are ignored.
        let old = NX_36
            .replace("\"edges\"", "\"links\"")
            .replace("{\"id\": 2}", "{\"id\": 2, \"color\": \"red\"}");
        assert_eq!(Graph::parse(&old).unwrap(), c4);
        // Ids 0..n−1 in any order keep their numbers; others take their place in `nodes`.
        let shuffled = NX_36.replace(
            "[{\"id\": 0}, {\"id\": 1}, {\"id\": 2}, {\"id\": 3}]",
            "[{\"id\": 3}, {\"id\": 1}, {\"id\": 0}, {\"id\": 2}]",
        );
        assert_eq!(Graph::parse(&shuffled).unwrap(), c4);
        let named = r#"{"nodes": [{"id": "a"}, {"id": "b"}, {"id": "c"}], "links": [{"source": "a", "target": "b"}, {"source": "c", "target": "b"}]}"#;
        assert_eq!(
            Graph::parse(named).unwrap(),
            Graph::from_edges(3, &[(0, 1), (1, 2)]).unwrap()
        );
        // networkx.write_edgelist, with and without its attribute dicts; comments.
        for text in [
            "0 1 {}\n1 2 {}\n2 3 {}\n3 0 {}\n",
            "# a 4-cycle\n0 1\n1,2\n\n2\t3  # the third\n3 0\n",
        ] {
            assert_eq!(Graph::parse(text).unwrap(), c4, "{text:?}");
        }
        // The project's own format is unchanged.
        assert_eq!(Graph::parse(&c4.to_json()).unwrap(), c4);
    }

    #[test]
    fn bad_node_link_and_edge_list_input_is_named() {
        let cases = [
            (
                NX_36.replace("\"directed\": false", "\"directed\": true"),
                "directed",
            ),
            (
                NX_36.replace("\"multigraph\": false", "\"multigraph\": true"),
                "multigraph",
            ),
            (
                NX_36.replace(
                    "{\"source\": 3, \"target\": 0}",
                    "{\"source\": 3, \"target\": 9}",
                ),
                "names node 9, which is not in \"nodes\"",
            ),
            (
                NX_36.replace("{\"id\": 3}", "{\"id\": 2}"),
                "node 2 is listed twice",
            ),
            (
                NX_36.replace("\"target\": 1}", "\"target\": 0}"),
                "self-loop",
            ),
            (
                "0 1\n1 x\n".to_string(),
                "line 2: a node id is a non-negative integer",
            ),
            ("0 1 2.5\n".to_string(), "line 1: only 'i j' per line"),
            ("0\n".to_string(), "line 1: an edge needs two node ids"),
            ("# nothing\n".to_string(), "no edge in it"),
            ("0 1\n1 0\n".to_string(), "edge [0, 1] is listed twice"),
        ];
        for (text, want) in cases {
            let e = Graph::parse(&text).unwrap_err().to_string();
            assert!(
                e.to_lowercase().contains(&want.to_lowercase()),
                "{text:?}: {e}"
            );
        }
        let e = Graph::parse("0 99999999999\n").unwrap_err();
        assert!(matches!(e, Error::TooManyNodes { .. }), "{e}");
    }

    #[test]
    fn rejects_bad_edges_naming_them() {
        assert_eq!(
            Graph::from_edges(3, &[(0, 1), (1, 1)]),
            Err(Error::SelfLoop(1))
        );
        assert_eq!(
            Graph::from_edges(3, &[(0, 1), (1, 0)]),
            Err(Error::DuplicateEdge(0, 1))
        );
        assert_eq!(
            Graph::from_edges(3, &[(0, 3)]),
            Err(Error::NodeOutOfRange { i: 0, j: 3, n: 3 })
        );
        let e = Graph::from_json(r#"{"n": 3, "edges": [[0, 1], [2, 7]]}"#).unwrap_err();
        assert!(e.to_string().contains("[2, 7]"), "{e}");
    }

    #[test]
    fn json_round_trip() {
        let g = Graph::from_edges(4, &[(2, 1), (0, 1), (3, 0)]).unwrap();
        let back = Graph::from_json(&g.to_json()).unwrap();
        assert_eq!(g, back);
        assert_eq!(back.edges(), &[(0, 1), (0, 3), (1, 2)]);
        assert_eq!(back.neighbors(0), &[1, 3]);
    }

    #[test]
    fn malformed_json_is_an_error() {
        for bad in [
            "",
            "{}",
            r#"{"n": 2}"#,
            r#"{"n": 2, "edges": [[0]]}"#,
            r#"{"n": -1, "edges": []}"#,
            r#"{"n": 2, "edges": [], "extra": 1}"#,
        ] {
            assert!(
                matches!(Graph::from_json(bad), Err(Error::GraphFormat(_))),
                "{bad}"
            );
        }
    }

    #[test]
    fn connectivity() {
        let g = Graph::from_edges(4, &[(0, 1), (2, 3)]).unwrap();
        assert_eq!(
            g.check_connected(),
            Err(Error::Disconnected { unreached: 2 })
        );
        let e = g.check_connected().unwrap_err().to_string();
        assert!(e.starts_with("graph is disconnected: λ2 = 0"), "{e}");
        let g = Graph::from_edges(4, &[(0, 1), (1, 2), (2, 3)]).unwrap();
        assert!(g.check_connected().is_ok());
    }

    #[test]
    fn ground_set_validation() {
        assert!(GroundSet::parse(5, "1,3").is_ok());
        assert_eq!(GroundSet::parse(5, " 3, 1 ").unwrap().nodes(), &[1, 3]);
        assert!(GroundSet::parse(5, "1,1").is_err());
        assert!(GroundSet::parse(5, "5").is_err());
        assert!(GroundSet::parse(2, "0,1").is_err());
        assert!(GroundSet::parse(5, "x").is_err());
        assert!(GroundSet::parse(5, "").unwrap().is_empty());
        assert_eq!(GroundSet::parse(5, "3").unwrap().with(1).nodes(), &[1, 3]);
    }

    #[test]
    fn complement_of_cycle() {
        let g = Graph::from_edges(5, &[(0, 1), (1, 2), (2, 3), (3, 4), (0, 4)]).unwrap();
        let c = g.complement();
        assert_eq!(c.edges().len(), 5);
        assert_eq!(c.regular_degree(), Some(2));
        assert!(!c.has_edge(0, 1) && c.has_edge(0, 2));
    }
}
