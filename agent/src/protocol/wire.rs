//! The bytes of the swarm's records when they leave a host: [`Tick`],
//! [`AgentPlan`], [`Delivered`] (with its [`AttackOrder`]) and [`SwarmInfo`],
//! little-endian, field by field in declaration order, floats by their bits.
//! A bridge carries these between hosts, so another host's boards hold the
//! very values the coordinator wrote — a designed K is never re-derived where
//! it could differ in the last bit.

use super::{
    AgentPlan, AttackOrder, Command, Delivered, MAX_DEGREE, MAX_DIM, OrderReceipt, SwarmInfo,
    TARGET_WORDS, Tick,
};
use thiserror::Error;

/// Why bytes are not a record.
#[derive(Debug, Error, PartialEq, Eq)]
#[error("{what}: {got} bytes where {need} were due")]
pub struct WireError {
    /// The record.
    pub what: &'static str,
    /// Its size.
    pub need: usize,
    /// The bytes given.
    pub got: usize,
}

/// A record with a fixed wire form.
pub trait Wire: Sized {
    /// Its name, for errors.
    const NAME: &'static str;
    /// Bytes on the wire.
    const SIZE: usize;
    /// Appends its bytes.
    fn put(&self, out: &mut Out);
    /// Reads it back (the reader holds at least [`Wire::SIZE`] bytes).
    fn get(r: &mut In<'_>) -> Self;

    /// Its bytes.
    fn to_bytes(&self) -> Vec<u8> {
        let mut out = Out(Vec::with_capacity(Self::SIZE));
        self.put(&mut out);
        out.0
    }

    /// The record of exactly [`Wire::SIZE`] bytes.
    fn from_bytes(bytes: &[u8]) -> Result<Self, WireError> {
        if bytes.len() != Self::SIZE {
            return Err(WireError {
                what: Self::NAME,
                need: Self::SIZE,
                got: bytes.len(),
            });
        }
        Ok(Self::get(&mut In(bytes)))
    }
}

/// Bytes being written.
#[derive(Debug, Default)]
pub struct Out(pub Vec<u8>);

impl Out {
    fn u64(&mut self, v: u64) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn u32(&mut self, v: u32) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn f64s(&mut self, v: &[f64]) {
        for x in v {
            self.u64(x.to_bits());
        }
    }
    fn u64s(&mut self, v: &[u64]) {
        for &x in v {
            self.u64(x);
        }
    }
}

/// Bytes being read; the caller checked there are enough.
#[derive(Debug)]
pub struct In<'a>(&'a [u8]);

impl In<'_> {
    fn take<const K: usize>(&mut self) -> [u8; K] {
        let (head, rest) = self.0.split_at(K);
        self.0 = rest;
        head.try_into().unwrap_or([0; K])
    }
    fn u64(&mut self) -> u64 {
        u64::from_le_bytes(self.take::<8>())
    }
    fn u32(&mut self) -> u32 {
        u32::from_le_bytes(self.take::<4>())
    }
    fn f64s<const K: usize>(&mut self) -> [f64; K] {
        std::array::from_fn(|_| f64::from_bits(self.u64()))
    }
    fn u64s<const K: usize>(&mut self) -> [u64; K] {
        std::array::from_fn(|_| self.u64())
    }
}

impl Wire for Tick {
    const NAME: &'static str = "a tick";
    const SIZE: usize = 8 * (5 + 2 * MAX_DIM + TARGET_WORDS);
    fn put(&self, o: &mut Out) {
        o.u64(self.step);
        o.u32(self.command.0);
        o.u32(self._pad);
        o.u64(self.heartbeat);
        o.u64(self.orders);
        o.u64(self.gain_epoch);
        o.f64s(&self.gain);
        o.u64s(&self.grounded);
        o.f64s(&self.relay);
    }
    fn get(r: &mut In<'_>) -> Self {
        Tick {
            step: r.u64(),
            command: Command(r.u32()),
            _pad: r.u32(),
            heartbeat: r.u64(),
            orders: r.u64(),
            gain_epoch: r.u64(),
            gain: r.f64s(),
            grounded: r.u64s(),
            relay: r.f64s(),
        }
    }
}

impl Wire for AgentPlan {
    const NAME: &'static str = "an agent's plan";
    const SIZE: usize =
        8 * (9 + 3 * MAX_DIM * MAX_DIM + 4 * MAX_DIM + MAX_DEGREE + MAX_DEGREE * MAX_DIM);
    fn put(&self, o: &mut Out) {
        o.u64s(&[
            self.id,
            self.dim,
            self.degree,
            self.spin_us,
            self.group,
            self.leader,
            self.pin,
        ]);
        o.f64s(&self.a);
        o.f64s(&self.b);
        o.f64s(&self.k);
        o.f64s(&self.x0);
        o.f64s(&self.h);
        o.u64s(&self.neighbors);
        o.f64s(&self.neighbor_h);
        o.u64s(&[self.noise, self.noise_seed]);
        o.f64s(&self.noise_process);
        o.f64s(&self.noise_measurement);
    }
    fn get(r: &mut In<'_>) -> Self {
        AgentPlan {
            id: r.u64(),
            dim: r.u64(),
            degree: r.u64(),
            spin_us: r.u64(),
            group: r.u64(),
            leader: r.u64(),
            pin: r.u64(),
            a: r.f64s(),
            b: r.f64s(),
            k: r.f64s(),
            x0: r.f64s(),
            h: r.f64s(),
            neighbors: r.u64s(),
            neighbor_h: r.f64s(),
            noise: r.u64(),
            noise_seed: r.u64(),
            noise_process: r.f64s(),
            noise_measurement: r.f64s(),
        }
    }
}

impl Wire for AttackOrder {
    const NAME: &'static str = "an attack order";
    const SIZE: usize = 8 * (TARGET_WORDS + 2 + 2 + 2 * MAX_DIM + MAX_DIM * MAX_DIM + 2);
    fn put(&self, o: &mut Out) {
        o.u64s(&self.targets);
        o.u64(self.at);
        o.u64(self.until);
        o.u32(self.kind);
        o.u32(self.flags);
        o.u32(self.source);
        o.u32(self.origin);
        o.f64s(&self.c);
        o.f64s(&self.abar);
        o.f64s(&self.k1);
        o.f64s(&[self.c1, self.w]);
    }
    fn get(r: &mut In<'_>) -> Self {
        let targets = r.u64s();
        let (at, until) = (r.u64(), r.u64());
        let (kind, flags, source, origin) = (r.u32(), r.u32(), r.u32(), r.u32());
        let (c, abar, k1) = (r.f64s(), r.f64s(), r.f64s());
        let [c1, w] = r.f64s();
        AttackOrder {
            targets,
            at,
            until,
            kind,
            flags,
            source,
            origin,
            c,
            abar,
            k1,
            c1,
            w,
        }
    }
}

impl Wire for Delivered {
    const NAME: &'static str = "a delivered order";
    const SIZE: usize = 8 + AttackOrder::SIZE;
    fn put(&self, o: &mut Out) {
        o.u64(self.sequence);
        self.order.put(o);
    }
    fn get(r: &mut In<'_>) -> Self {
        Delivered {
            sequence: r.u64(),
            order: AttackOrder::get(r),
        }
    }
}

impl Wire for OrderReceipt {
    const NAME: &'static str = "an order's receipt";
    const SIZE: usize = 16;
    fn put(&self, o: &mut Out) {
        o.u64(self.sequence);
        o.u64(self.applied);
    }
    fn get(r: &mut In<'_>) -> Self {
        OrderReceipt {
            sequence: r.u64(),
            applied: r.u64(),
        }
    }
}

impl Wire for SwarmInfo {
    const NAME: &'static str = "the swarm's facts";
    const SIZE: usize = 16;
    fn put(&self, o: &mut Out) {
        o.u64(self.n_agents);
        o.u64(self.ready);
    }
    fn get(r: &mut In<'_>) -> Self {
        SwarmInfo {
            n_agents: r.u64(),
            ready: r.u64(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A record's wire form has exactly its memory's size (every field 8 bytes
    /// or a pair of 4, no padding): a field added to the type and not here
    /// changes the size and fails this.
    fn same_size<T: Wire>() {
        assert_eq!(T::SIZE, std::mem::size_of::<T>(), "{}", T::NAME);
    }

    #[test]
    fn every_record_round_trips_bit_for_bit_and_wrong_lengths_are_refused() {
        same_size::<Tick>();
        same_size::<AgentPlan>();
        same_size::<AttackOrder>();
        same_size::<Delivered>();
        same_size::<OrderReceipt>();
        same_size::<SwarmInfo>();
        let mut t = Tick::INITIAL;
        t.step = 41;
        t.command = Command::RUN;
        t.heartbeat = 7;
        t.gain = [0.1 + 0.2, -0.0, f64::MIN_POSITIVE, 1e300, 0.0, 0.0];
        t.grounded[3] = 1 << 9;
        t.relay[1] = -3.25;
        let back = Tick::from_bytes(&t.to_bytes()).unwrap();
        assert_eq!(back, t);
        assert_eq!(back.gain[1].to_bits(), (-0.0f64).to_bits());
        let mut p = AgentPlan::EMPTY;
        p.id = 5;
        p.dim = 2;
        p.a[1] = 1.07;
        p.neighbors[3] = 19;
        p.neighbor_h[7] = 2.5;
        // Each noise field its own value, so a swapped pair would show.
        p.noise = crate::protocol::NOISE_PROCESS | crate::protocol::NOISE_MEASUREMENT;
        p.noise_seed = u64::MAX - 7;
        p.noise_process[0] = 1e-3;
        p.noise_measurement[0] = 2e-3;
        p.noise_measurement[MAX_DIM + 1] = -0.0;
        let back = AgentPlan::from_bytes(&p.to_bytes()).unwrap();
        assert_eq!(back, p);
        assert_eq!(
            back.noise()
                .map(|n| (n.seed, n.process.map(|f| f[0]), n.measurement.map(|f| f[0]))),
            Some((u64::MAX - 7, Some(1e-3), Some(2e-3)))
        );
        let mut d = Delivered::NONE;
        d.sequence = 3;
        d.order.kind = AttackOrder::FREEZE;
        d.order.targets[0] = 1;
        d.order.c[0] = 60.0;
        d.order.w = 0.5;
        assert_eq!(Delivered::from_bytes(&d.to_bytes()).unwrap(), d);
        d.order.origin = 2;
        assert_eq!(Delivered::from_bytes(&d.to_bytes()).unwrap(), d);
        let r = OrderReceipt::of(7, &d);
        assert_eq!(r.applied, 0);
        assert_eq!(OrderReceipt::from_bytes(&r.to_bytes()).unwrap(), r);
        d.order.kind = 0;
        assert_eq!(
            OrderReceipt::of(7, &d).applied,
            crate::protocol::NO_STEP,
            "refused"
        );
        let info = SwarmInfo {
            n_agents: 20,
            ready: 1,
        };
        assert_eq!(SwarmInfo::from_bytes(&info.to_bytes()).unwrap(), info);
        let short = Tick::from_bytes(&t.to_bytes()[1..]).unwrap_err();
        assert_eq!(
            short.to_string(),
            format!(
                "a tick: {} bytes where {} were due",
                Tick::SIZE - 1,
                Tick::SIZE
            )
        );
    }
}
