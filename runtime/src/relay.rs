//! The attack relay: how an order on the fault-injection port (`S/attack`)
//! reaches the agents (`S/orders`). The coordinator's clock takes each order,
//! checks it as the attacker did, stamps it with the one step at which every
//! target applies it — its own step, or the first step not yet issued when it
//! arrives after that — and delivers it before that step's tick; the recorder
//! writes it to `attacks.jsonl`. The defender is never handed an order.
//!
//! No accepted order is lost: at most [`ATTACK_SLOTS`] orders are delivered
//! beyond what every agent is known to have read (the orders counted by the last
//! tick whose step all agents completed), and the rest wait on the attack port,
//! whose attackers append only while it has room.
//!
//! **Across hosts**, the coordinator's host's bridge appends to this port the
//! orders of the other hosts' ports, each stamped with its origin
//! ([`AttackOrder::origin`]). An attacker on another host grounds agents of
//! that host only (a host's port is a compromised node's channel there): an
//! order from host h naming an agent elsewhere is refused and recorded so. The
//! coordinator's own host is where the scenario's attacks start: its orders
//! may name any agent.

use crate::plan::Plan;
use agent::protocol::{ATTACK_SLOTS, AttackOrder, Delivered};
use law::AgentSet;
use rundir::hosts::Layout;
use rundir::summary::{AppliedAttack, OrderSource};
use std::collections::HashMap;

/// The relay's bookkeeping; the boards are the swarm's.
#[derive(Debug, Default)]
pub struct Relay {
    /// Orders delivered (and taken) so far: the next sequence number.
    delivered: u64,
    /// Orders every agent is known to have read.
    read_by_all: u64,
    /// Attacker processes the coordinator started for the scenario's attacks.
    scenario_pids: HashMap<u32, usize>,
    /// The hosts (none: the swarm runs on one).
    hosts: Option<Layout>,
}

impl Relay {
    /// Orders delivered so far (what the next tick counts).
    pub fn delivered(&self) -> u64 {
        self.delivered
    }

    /// How many more orders may be delivered now.
    pub fn room(&self) -> u64 {
        (self.read_by_all + ATTACK_SLOTS as u64).saturating_sub(self.delivered)
    }

    /// Every agent completed a step whose tick counted `orders`: they have read them.
    pub fn read_up_to(&mut self, orders: u64) {
        self.read_by_all = self.read_by_all.max(orders);
    }

    /// The swarm spans the hosts of `layout`: orders may come through their ports.
    pub fn across(&mut self, layout: Layout) {
        self.hosts = Some(layout);
    }

    /// The attacker process `pid` carries the scenario's attack `index`.
    pub fn scenario_attacker(&mut self, pid: u32, index: usize) {
        self.scenario_pids.insert(pid, index);
    }

    /// Admits order `wire` (the next one, number [`delivered`](Self::delivered))
    /// when the first step not yet issued is `next`: what to deliver and what to
    /// record. An order that does not decode or does not fit the plan (a
    /// process other than the attacker may write the port) is delivered empty,
    /// which every agent ignores, and recorded as refused.
    pub fn admit(
        &mut self,
        wire: &AttackOrder,
        next: u64,
        plan: &Plan,
    ) -> (Delivered, AppliedAttack) {
        let sequence = self.delivered;
        self.delivered += 1;
        // Pids are this host's: an order from another host is never the
        // scenario's, whatever its pid.
        let source = match self.scenario_pids.get(&wire.source) {
            Some(&index) if wire.origin == 0 => OrderSource::Scenario { index },
            _ => OrderSource::Attacker,
        };
        let targets = AgentSet::from_words(wire.targets)
            .iter()
            .collect::<Vec<_>>();
        let mut record = AppliedAttack {
            sequence,
            source,
            pid: Some(wire.source),
            attack: law::Attack {
                nodes: targets.clone(),
                at: wire.at,
                mode: law::AttackMode::Release {},
            },
            applied: None,
            refused: None,
            host: None,
        };
        let refuse = |mut record: AppliedAttack, why: String| {
            record.refused = Some(why);
            (
                Delivered {
                    sequence,
                    order: AttackOrder::NONE,
                },
                record,
            )
        };
        let Some(order) = wire.order() else {
            return refuse(record, format!("unknown order kind {}", wire.kind));
        };
        record.attack = order.written(targets.clone(), plan.dim());
        if wire.origin != 0 {
            let h = wire.origin as usize - 1;
            let Some((layout, host)) = self
                .hosts
                .as_ref()
                .and_then(|l| l.hosts.get(h).map(|host| (l, host)))
            else {
                return refuse(
                    record,
                    format!("it came from host #{h}, which this swarm does not have"),
                );
            };
            record.host = Some(host.name.clone());
            let elsewhere: Vec<usize> = targets
                .iter()
                .copied()
                .filter(|&i| layout.host_of(i) != Some(h))
                .collect();
            if !elsewhere.is_empty() {
                let why = format!(
                    "agents {} do not run on host {:?}, whose port it came through (an attacker \
                     on a host grounds that host's agents)",
                    crate::error::abbreviate(&elsewhere),
                    host.name
                );
                return refuse(record, why);
            }
        }
        if let Err(e) = record
            .attack
            .resolve(plan.n(), plan.graph.max_degree(), &plan.law)
        {
            return refuse(record, e.to_string());
        }
        let applied = order.at.max(next);
        record.applied = Some(applied);
        let delivered = Delivered {
            sequence,
            order: AttackOrder {
                at: applied,
                ..*wire
            },
        };
        (delivered, record)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use law::{Grounding, Order};
    use rundir::scenario::{NETWORK_SCENARIO, parse};
    use std::path::Path;

    fn plan() -> Plan {
        Plan::build(
            &parse(Path::new("t.toml"), NETWORK_SCENARIO.to_string()).unwrap(),
            &crate::host::LIMITS,
        )
        .unwrap()
    }

    fn freeze(nodes: &[usize], at: u64) -> AttackOrder {
        AttackOrder::new(
            &AgentSet::from_ids(nodes).unwrap(),
            &Order {
                at,
                what: Grounding::Freeze { c: None },
            },
        )
    }

    #[test]
    fn an_order_applies_at_its_step_or_at_the_first_step_not_yet_issued() {
        let plan = plan();
        let mut r = Relay::default();
        let (d, rec) = r.admit(&freeze(&[1, 2], 50), 10, &plan);
        assert_eq!((d.sequence, d.order.at), (0, 50));
        assert_eq!(rec.applied, Some(50));
        assert_eq!(rec.attack.at, 50);
        // Late: every target applies it at the same, next step; the record keeps
        // the step asked for.
        let (d, rec) = r.admit(&freeze(&[1, 2], 50), 61, &plan);
        assert_eq!((d.sequence, d.order.at), (1, 61));
        assert_eq!((rec.attack.at, rec.applied), (50, Some(61)));
        assert_eq!(rec.attack.nodes, vec![1, 2]);
        assert_eq!(rec.source, OrderSource::Attacker);
        assert_eq!(rec.pid, Some(std::process::id()));
        assert_eq!(d.order.targets, freeze(&[1, 2], 0).targets);
    }

    #[test]
    fn orders_that_do_not_fit_the_plan_are_refused_not_delivered() {
        let plan = plan();
        let mut r = Relay::default();
        r.scenario_attacker(std::process::id(), 3);
        let mut unknown = freeze(&[1], 5);
        unknown.kind = 99;
        let mut huge = freeze(&[1], 5);
        huge.c[0] = 1e300;
        huge.flags |= 1;
        for (i, (wire, why)) in [
            (unknown, "unknown order kind 99"),
            (freeze(&[plan.n()], 5), "does not exist"),
            (huge, "too large"),
        ]
        .into_iter()
        .enumerate()
        {
            let (d, rec) = r.admit(&wire, 0, &plan);
            assert_eq!(d.sequence, i as u64);
            assert_eq!(d.order, AttackOrder::NONE, "{why}");
            assert!(
                rec.refused.as_deref().is_some_and(|w| w.contains(why)),
                "{rec:?}"
            );
            assert_eq!(rec.applied, None);
            assert_eq!(rec.source, OrderSource::Scenario { index: 3 });
        }
    }

    #[test]
    fn an_order_from_another_host_grounds_that_hosts_agents_only() {
        let plan = plan();
        let n = plan.n();
        let text = format!(
            "insecure = true\n[[host]]\nname = \"a\"\nagents = \"0-{}\"\nendpoint = \
             \"tcp/10.0.0.1:7447\"\n[[host]]\nname = \"b\"\nagents = \"{}-{}\"\nendpoint = \
             \"tcp/10.0.0.2:7447\"\n",
            n / 2 - 1,
            n / 2,
            n - 1
        );
        let layout = Layout::parse(&text, n).unwrap();
        let from_b = |nodes: &[usize]| AttackOrder {
            origin: 2,
            ..freeze(nodes, 5)
        };
        // Alone, a swarm has no other host to take orders from.
        let (d, rec) = Relay::default().admit(&from_b(&[n - 1]), 0, &plan);
        assert_eq!(d.order, AttackOrder::NONE);
        assert!(
            rec.refused
                .unwrap()
                .contains("host #1, which this swarm does not have")
        );
        let mut r = Relay::default();
        r.across(layout);
        // Its pid is another host's, even when it equals a scenario attacker's here.
        r.scenario_attacker(std::process::id(), 0);
        let (d, rec) = r.admit(&from_b(&[n - 1, n / 2]), 0, &plan);
        assert_eq!((d.order.at, rec.applied), (5, Some(5)));
        assert_eq!(rec.host.as_deref(), Some("b"));
        assert_eq!(rec.source, OrderSource::Attacker);
        let (d, rec) = r.admit(&from_b(&[0, n - 1]), 0, &plan);
        assert_eq!((d.sequence, d.order), (1, AttackOrder::NONE));
        assert_eq!(rec.host.as_deref(), Some("b"));
        let why = rec.refused.unwrap();
        assert!(why.contains("agents 0 do not run on host \"b\""), "{why}");
        assert_eq!(
            rec.attack.mode.name(),
            "freeze",
            "the record says what was refused"
        );
        // The coordinator's host (origin 0) may name any agent.
        let (d, rec) = r.admit(&freeze(&[0, n - 1], 7), 0, &plan);
        assert_eq!((d.order.at, rec.host), (7, None));
    }

    #[test]
    fn at_most_a_ring_of_orders_is_in_flight_beyond_what_all_agents_read() {
        let plan = plan();
        let mut r = Relay::default();
        assert_eq!(r.room(), ATTACK_SLOTS as u64);
        for _ in 0..ATTACK_SLOTS {
            r.admit(&freeze(&[1], 5), 0, &plan);
        }
        assert_eq!(r.room(), 0);
        r.read_up_to(10);
        assert_eq!(r.room(), 10);
        r.read_up_to(3);
        assert_eq!(r.room(), 10, "what all have read never goes back");
    }
}
