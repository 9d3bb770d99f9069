//! ARCHITECTURE.md held against the code: every constant it quotes as
//! "`NAME` = value" must be a constant this test knows, with that value. A
//! constant changed in the code, or a number changed in the document, fails here
//! until both agree; a newly quoted name fails until it is added below.

use std::time::Duration;

#[derive(Debug, Clone, Copy, PartialEq)]
enum Value {
    Count(u64),
    Time(Duration),
}

/// The constants the document may quote.
fn known(name: &str) -> Option<Value> {
    use Value::{Count, Time};
    Some(match name {
        "MAX_DIM" => Count(law::MAX_DIM as u64),
        "MAX_AGENTS" => Count(law::MAX_AGENTS as u64),
        "MAX_DEGREE" => Count(agent::protocol::MAX_DEGREE as u64),
        "ATTACK_SLOTS" => Count(agent::protocol::ATTACK_SLOTS as u64),
        "ATTACK_BUFFER" => Count(agent::protocol::ATTACK_BUFFER as u64),
        "EXTRA_STATE_READERS" => Count(agent::protocol::EXTRA_STATE_READERS as u64),
        "COORDINATOR_SILENCE_MS" => Time(Duration::from_millis(
            agent::protocol::COORDINATOR_SILENCE_MS,
        )),
        "HEARTBEAT_PERIOD_MS" => Time(Duration::from_millis(agent::protocol::HEARTBEAT_PERIOD_MS)),
        "WAIT_SLICE" => Time(agent::transport::WAIT_SLICE),
        "SCAN_PERIOD" => Time(runtime::swarm::SCAN_PERIOD),
        "STOP_GRACE" => Time(runtime::children::STOP_GRACE),
        "PACKED_AGENT_STEP" => Time(runtime::pace::PACKED_AGENT_STEP),
        "FORMAT_VERSION" => Count(u64::from(rundir::summary::FORMAT_VERSION)),
        "REJOIN_WINDOW" => Count(runtime::defence::residual::REJOIN_WINDOW as u64),
        "FLOOR_WINDOW" => Count(runtime::defence::FLOOR_WINDOW),
        "FLOOR_WINDOW_MIN" => Count(runtime::defence::FLOOR_WINDOW_MIN),
        "NOISE_FIT_MARGIN" => Count(runtime::defence::NOISE_FIT_MARGIN as u64),
        _ => return None,
    })
}

/// Every "`NAME` = number [unit]" in `text`, as (name, value, the text quoted).
fn quoted(text: &str) -> Vec<(String, Value, String)> {
    let mut out = Vec::new();
    let mut rest = text;
    while let Some(start) = rest.find('`') {
        rest = &rest[start + 1..];
        let Some(end) = rest.find('`') else { break };
        let name = &rest[..end];
        let after = &rest[end + 1..];
        let is_const = !name.is_empty()
            && name
                .chars()
                .all(|c| c.is_ascii_uppercase() || c.is_ascii_digit() || c == '_');
        if let (true, Some(v)) = (is_const, after.strip_prefix(" = ")) {
            let digits: String = v
                .chars()
                .take_while(|c| c.is_ascii_digit() || *c == ',')
                .collect();
            let number: u64 = digits.replace(',', "").parse().unwrap_or_else(|_| {
                panic!("`{name}` = …: no number in {:?}", &v[..v.len().min(20)])
            });
            let unit = v[digits.len()..].trim_start();
            let value = if unit.starts_with("µs") {
                Value::Time(Duration::from_micros(number))
            } else if unit.starts_with("ms") {
                Value::Time(Duration::from_millis(number))
            } else if unit.starts_with("s ") || unit.starts_with("s)") || unit.starts_with("s,") {
                Value::Time(Duration::from_secs(number))
            } else {
                Value::Count(number)
            };
            out.push((
                name.to_string(),
                value,
                format!("`{name}` = {digits} {unit:.4}"),
            ));
        }
        rest = after;
    }
    out
}

#[test]
fn architecture_quotes_the_constants_the_code_has() {
    let text = include_str!("../ARCHITECTURE.md");
    let found = quoted(text);
    assert!(
        found.len() >= 10,
        "expected the document's constants, found {found:?}"
    );
    for (name, value, quote) in &found {
        let code = known(name).unwrap_or_else(|| {
            panic!("ARCHITECTURE.md quotes {quote:?}: add `{name}` to this test's table")
        });
        assert_eq!(
            *value, code,
            "ARCHITECTURE.md says {quote:?}; the code has {code:?}"
        );
    }
}

#[test]
fn the_scanner_reads_units_and_separators() {
    let q = quoted("a `X_MS` = 2,000 ms b `N` = 64 (c) `T` = 3 s, `U` = 50 µs `lower` = 4");
    let v: Vec<(String, Value)> = q.into_iter().map(|(n, v, _)| (n, v)).collect();
    assert_eq!(
        v,
        [
            ("X_MS".to_string(), Value::Time(Duration::from_millis(2000))),
            ("N".to_string(), Value::Count(64)),
            ("T".to_string(), Value::Time(Duration::from_secs(3))),
            ("U".to_string(), Value::Time(Duration::from_micros(50))),
        ]
    );
}
