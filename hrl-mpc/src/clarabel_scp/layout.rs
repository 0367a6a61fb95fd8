//! The problem's variables: how each slack penalty is encoded ([`Encoding`]), the keep-out
//! slots ([`Slot`]) and where every variable sits ([`Layout`]).

use crate::settings::PenaltyEncoding;
use crate::spec::MpcSpec;

/// How a slack's penalty is encoded.
#[derive(Debug, Clone, Copy)]
pub(super) enum Encoding {
    /// `w·s`, with `s ≥ 0`.
    Linear,
    /// `w·s²`.
    Quadratic,
    /// `m − 1` chained cones and `w·a²` on the last auxiliary.
    Chain(u32),
    /// Power cone with exponent `1/q`, linear cost on `t`.
    PowerCone(f64),
}

impl Encoding {
    /// Each keep-out class's encoding, as `penalty_encoding` asks.
    pub(super) fn of_classes(spec: &MpcSpec, penalty_encoding: PenaltyEncoding) -> Vec<Encoding> {
        spec.keep_outs
            .iter()
            .map(|c| match c.penalty.power_of_two() {
                _ if penalty_encoding == PenaltyEncoding::PowerCone && c.penalty.power > 1.0 => {
                    Encoding::PowerCone(1.0 / c.penalty.power)
                }
                Some(0) => Encoding::Linear,
                Some(1) => Encoding::Quadratic,
                Some(m) => Encoding::Chain(m),
                None => Encoding::PowerCone(1.0 / c.penalty.power),
            })
            .collect()
    }

    /// The number of auxiliary variables per step.
    pub(super) fn n_aux(self) -> usize {
        match self {
            Encoding::Linear | Encoding::Quadratic => 0,
            Encoding::Chain(m) => (m - 1) as usize,
            Encoding::PowerCone(_) => 1,
        }
    }
}

/// A keep-out slot: one possible geometry of a class, with its rows for `k = 1..=N`.
#[derive(Debug, Clone)]
pub(super) struct Slot {
    pub(super) class: usize,
    /// Row of the linearised constraint at step `k` (index `k − 1`).
    pub(super) rows: Vec<usize>,
    /// Positions in `A`'s values of the two position coefficients at step `k`.
    pub(super) coefficients: Vec<[usize; 2]>,
}

/// The variables: `u_0..u_{N-1} | x_1..x_N | slacks (slot, k=1..N) | auxiliaries`.
#[derive(Debug, Clone)]
pub(super) struct Layout {
    pub(super) nx: usize,
    pub(super) nu: usize,
    pub(super) n: usize,
    pub(super) x_offset: usize,
    pub(super) slack_offset: usize,
    /// Per slot, its class.
    pub(super) slot_class: Vec<usize>,
    /// Per class, its slot indices.
    pub(super) class_slots: Vec<Vec<usize>>,
    /// Per slot, the column of its first auxiliary.
    aux_of_slot: Vec<usize>,
    pub(super) n_vars: usize,
}

impl Layout {
    /// The layout of `spec`'s problem with the classes' `encodings`.
    pub(super) fn new(spec: &MpcSpec, encodings: &[Encoding]) -> Self {
        let nx = spec.dynamics.n_states();
        let nu = spec.dynamics.n_inputs();
        let n = spec.horizon;
        let x_offset = n * nu;
        let slack_offset = x_offset + n * nx;
        let mut slot_class = Vec::new();
        let mut class_slots = vec![Vec::new(); spec.keep_outs.len()];
        for (c, class) in spec.keep_outs.iter().enumerate() {
            for _ in 0..class.capacity {
                class_slots[c].push(slot_class.len());
                slot_class.push(c);
            }
        }
        let n_slots = slot_class.len();
        let aux_offset = slack_offset + n_slots * n;
        let mut aux_of_slot = Vec::with_capacity(n_slots);
        let mut n_vars = aux_offset;
        for &c in &slot_class {
            aux_of_slot.push(n_vars);
            n_vars += encodings[c].n_aux() * n;
        }
        Self {
            nx,
            nu,
            n,
            x_offset,
            slack_offset,
            slot_class,
            class_slots,
            aux_of_slot,
            n_vars,
        }
    }

    /// The column of input `i` at step `k` (`0..N`).
    pub(super) fn u_col(&self, k: usize, i: usize) -> usize {
        k * self.nu + i
    }

    /// The column of state `i` at step `k` (`1..=N`).
    pub(super) fn x_col(&self, k: usize, i: usize) -> usize {
        self.x_offset + (k - 1) * self.nx + i
    }

    /// The column of a slot's slack at step `k` (`1..=N`).
    pub(super) fn slack_col(&self, slot: usize, k: usize) -> usize {
        self.slack_offset + slot * self.n + (k - 1)
    }

    /// The column of a slot's auxiliary `j` (of `per`) at step `k` (`1..=N`).
    pub(super) fn aux_col(&self, slot: usize, k: usize, j: usize, per: usize) -> usize {
        self.aux_of_slot[slot] + (k - 1) * per + j
    }
}
