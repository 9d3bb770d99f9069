//! A seeded fuzz corpus of scenario files and graph files: the shipped ones,
//! each mutated a few hundred ways (values swapped for huge, negative, NaN,
//! mistyped ones; lines deleted, doubled, swapped; keys invented; text cut
//! short). Every case must parse and plan, or be refused with an error that
//! names its field — never a panic, never a hang.

use rundir::scenario::parse;
use runtime::plan::Plan;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::Path;
use std::time::{Duration, Instant};
use topology::rng::Rng;

const SCENARIOS: [(&str, &str); 9] = [
    ("network.toml", include_str!("../scenarios/network.toml")),
    (
        "section-6-1-grounded-100.toml",
        include_str!("../scenarios/section-6-1-grounded-100.toml"),
    ),
    (
        "section-6-1-grounded-20.toml",
        include_str!("../scenarios/section-6-1-grounded-20.toml"),
    ),
    (
        "section-6-1-leaderless-100.toml",
        include_str!("../scenarios/section-6-1-leaderless-100.toml"),
    ),
    (
        "section-6-1-leaderless-20.toml",
        include_str!("../scenarios/section-6-1-leaderless-20.toml"),
    ),
    (
        "section-6-2.toml",
        include_str!("../scenarios/section-6-2.toml"),
    ),
    (
        "section-6-3-one-more.toml",
        include_str!("../scenarios/section-6-3-one-more.toml"),
    ),
    (
        "section-6-3-two-more.toml",
        include_str!("../scenarios/section-6-3-two-more.toml"),
    ),
    (
        "section-6-3.toml",
        include_str!("../scenarios/section-6-3.toml"),
    ),
];

/// Values a mutation writes in place of one.
const VALUES: [&str; 18] = [
    "0",
    "-1",
    "1e308",
    "-1e308",
    "nan",
    "inf",
    "\"x\"",
    "[]",
    "[1.0]",
    "[[1.0]]",
    "true",
    "99999999999999",
    "1025",
    "3",
    "2.5",
    "{}",
    "[[1.0, 2.0], [3.0]]",
    "\"release\"",
];

/// Longest a case may take (a bound on hangs, not a speed target).
const CASE_BOUND: Duration = Duration::from_secs(30);

fn mutate(text: &str, rng: &mut Rng) -> String {
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    for _ in 0..1 + rng.index(3) {
        let i = rng.index(lines.len());
        match rng.index(6) {
            0 | 1 => {
                // A value swapped for another, where the line has one.
                if let Some((k, _)) = lines[i].split_once('=') {
                    let v = VALUES[rng.index(VALUES.len())];
                    lines[i] = format!("{k}= {v}");
                }
            }
            2 => {
                lines.remove(i);
            }
            3 => {
                let l = lines[i].clone();
                lines.insert(i, l);
            }
            4 => {
                let j = rng.index(lines.len());
                lines.swap(i, j);
            }
            _ => lines.insert(i, format!("invented_{} = 1", rng.index(100))),
        }
        if lines.is_empty() {
            break;
        }
    }
    let mut out = lines.join("\n");
    if rng.index(10) == 0 {
        // Cut short at a character boundary.
        let cut = rng.index(out.len().max(1));
        let cut = (0..=cut)
            .rev()
            .find(|&c| out.is_char_boundary(c))
            .unwrap_or(0);
        out.truncate(cut);
    }
    out
}

#[test]
fn mutated_scenarios_are_planned_or_refused_by_field() {
    let mut rng = Rng::new(20261216);
    let (mut refused, mut planned) = (0, 0);
    for round in 0..120 {
        for (file, text) in SCENARIOS {
            let case = mutate(text, &mut rng);
            let t = Instant::now();
            let outcome = catch_unwind(AssertUnwindSafe(|| {
                let ls = parse(Path::new(file), case.clone())?;
                Plan::build(&ls, &runtime::host::LIMITS).map(|_| ())
            }));
            let took = t.elapsed();
            assert!(
                took < CASE_BOUND,
                "{file} round {round} took {took:?}:\n{case}"
            );
            match outcome {
                Err(_) => panic!("{file} round {round} panicked on:\n{case}"),
                Ok(Ok(())) => planned += 1,
                Ok(Err(e)) => {
                    refused += 1;
                    assert!(!e.field.is_empty() && !e.why.is_empty(), "{e}");
                    // The field is a key path (graph.n, attack[0]) or where the
                    // text is malformed (toml (line …)).
                    let named = e
                        .field
                        .chars()
                        .next()
                        .is_some_and(|c| c.is_ascii_lowercase());
                    assert!(named, "{file} round {round}: unnamed field in {e}:\n{case}");
                    assert!(e.to_string().contains(&e.field), "{e}");
                }
            }
        }
    }
    assert_eq!(planned + refused, 120 * SCENARIOS.len());
    // The corpus exercises both sides.
    assert!(
        refused > 300 && planned > 50,
        "{refused} refused, {planned} planned"
    );
}

#[test]
fn mutated_graph_files_are_read_or_refused() {
    let g = topology::generate::random_regular(20, 6, 1051, Default::default()).expect("graph");
    // The three formats `Graph::parse` reads: the project's, networkx's
    // node-link JSON, an edge list.
    let node_link = format!(
        "{{\"directed\": false, \"multigraph\": false, \"graph\": {{}}, \"nodes\": [{}], \"edges\": [{}]}}",
        (0..g.n())
            .map(|i| format!("{{\"id\": {i}}}"))
            .collect::<Vec<_>>()
            .join(", "),
        g.edges()
            .iter()
            .map(|(i, j)| format!("{{\"source\": {i}, \"target\": {j}}}"))
            .collect::<Vec<_>>()
            .join(", ")
    );
    let edge_list: String = g
        .edges()
        .iter()
        .map(|(i, j)| format!("{i} {j} {{}}\n"))
        .collect();
    let formats = [g.to_json(), node_link, edge_list];
    for f in &formats {
        assert_eq!(topology::Graph::parse(f).expect("unmutated"), g);
    }
    let mut rng = Rng::new(7);
    let (mut read, mut refused) = (0, 0);
    for round in 0..1200 {
        let mut case = formats[round % formats.len()].clone();
        for _ in 0..1 + rng.index(3) {
            let at = rng.index(case.len());
            let at = (0..=at)
                .rev()
                .find(|&c| case.is_char_boundary(c))
                .unwrap_or(0);
            match rng.index(4) {
                0 => case.insert_str(at, VALUES[rng.index(VALUES.len())]),
                1 => {
                    let end = (at + 1 + rng.index(8)).min(case.len());
                    let end = (end..=case.len())
                        .find(|&c| case.is_char_boundary(c))
                        .unwrap_or(case.len());
                    case.replace_range(at..end, "");
                }
                2 => {
                    case = case.replacen(
                        "\"n\": 20",
                        &format!("\"n\": {}", VALUES[rng.index(VALUES.len())]),
                        1,
                    )
                }
                _ => case.truncate(at),
            }
        }
        let outcome = catch_unwind(|| topology::Graph::parse(&case));
        match outcome {
            Err(_) => panic!("round {round} panicked on:\n{case}"),
            Ok(Ok(_)) => read += 1,
            Ok(Err(e)) => {
                refused += 1;
                assert!(!e.to_string().is_empty());
            }
        }
    }
    assert!(refused > 500 && read > 50, "{read} read, {refused} refused");
}
