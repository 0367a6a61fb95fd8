//! The hard constraints as the interior point sees them: their kinds, the planar-ball shape
//! with precomputed indices, the slacks, their gradients and the constraint Jacobian.

use std::ops::Range;

use super::{Dims, FastMpc, PAPER_DIMS};
use crate::spec::HardConstraint;

/// What one inequality constraint `c(v) ≤ 0` bounds: `v` is the state `x_k` or the input `u_k`
/// of its stage, and `c` is normalised to about distance units.
#[derive(Debug, Clone, Copy)]
pub(super) enum Kind {
    /// `(‖v[idx] − centre‖² − r²) / (2r)`; `idx` and `centre` are `span` in the flat index and
    /// centre arrays.
    Ball {
        radius: f64,
        /// `1 / r` (divisions are slow, and this is the hot loop).
        inv_radius: f64,
    },
    /// `sign · (v[idx] − bound)`, one index.
    Linear { sign: f64, bound: f64 },
}

impl Kind {
    pub(super) fn ball(radius: f64) -> Self {
        Kind::Ball {
            radius,
            inv_radius: 1.0 / radius,
        }
    }
}

#[derive(Debug, Clone, Copy)]
pub(super) struct Constraint {
    /// `k`: `x_k` (`1..=N`) for state constraints, `u_k` (`0..N`) for input constraints.
    pub(super) stage: usize,
    pub(super) on_state: bool,
    pub(super) kind: Kind,
    /// Range in `FastMpc::con_idx` / `con_centre` and in `Work::con_grad`.
    pub(super) span: (usize, usize),
}

/// A hard constraint of the common shape, a norm ball on two entries of one stage's state or
/// input (the paper's speed, arena and input bounds), with every index its hot loops need
/// precomputed: [`FastMpc::planar`] holds one per constraint when all have this shape, and the
/// loops over constraints then read them instead of the general spans (the same arithmetic in
/// the same order, so the same iterates; fewer instructions).
#[derive(Debug, Clone, Copy)]
pub(super) struct PlanarBall {
    /// Where it reads and writes.
    pub(super) indices: BallIndices,
    pub(super) centre: [f64; 2],
    pub(super) inv_radius: f64,
    /// `r²` and `1 / (2r)`, the factors of `c` (the same products as the general loop's).
    pub(super) radius_sq: f64,
    pub(super) half_inv_radius: f64,
}

/// Where a [`PlanarBall`] reads and writes in the flat stage arrays.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) struct BallIndices {
    pub(super) on_state: bool,
    /// The two entries in the flat stage arrays: `x` (`(N + 1) × n_x`) for a state constraint,
    /// `u` (`N × n_u`) for an input constraint.
    pub(super) at: [usize; 2],
    /// Entries `(0, 0)`, `(0, 1)`, `(1, 0)`, `(1, 1)` of its block in the flat per-stage
    /// matrices (`Work::stage_m` or `Work::input_m`).
    pub(super) block_at: [usize; 4],
}

impl BallIndices {
    /// The indices of a ball on the entries `idx` of stage `stage`'s state (`on_state`, `dim`
    /// entries per stage) or input.
    const fn new(on_state: bool, stage: usize, dim: usize, idx: [usize; 2]) -> Self {
        let block = stage * dim * dim;
        Self {
            on_state,
            at: [stage * dim + idx[0], stage * dim + idx[1]],
            block_at: [
                block + idx[0] * dim + idx[0],
                block + idx[0] * dim + idx[1],
                block + idx[1] * dim + idx[0],
                block + idx[1] * dim + idx[1],
            ],
        }
    }
}

/// The number of hard constraints of the paper's layout ([`PAPER_BALLS`]).
pub(super) const PAPER_BALL_COUNT: usize = 15;

/// The indices of the paper's hard constraints at its sizes (`N = 5`, `n_x = 4`, `n_u = 2`), in
/// the order [`ConstraintSet::new`] gives them for the predator–prey specs: the input norm on
/// `u_k`, `k = 0..5`, then the speed `(x_k[2], x_k[3])` and the arena `(x_k[0], x_k[1])` on
/// `k = 1..=5`. Where a spec's balls have exactly these indices ([`FastMpc::paper_balls`]), the
/// loops over them are unrolled with these as constants ([`for_each_ball`]): no index is loaded
/// and no branch on `on_state` is taken (the same arithmetic in the same order).
pub(super) const PAPER_BALLS: [BallIndices; PAPER_BALL_COUNT] = {
    let mut table = [BallIndices::new(false, 0, 2, [0, 1]); PAPER_BALL_COUNT];
    let mut k = 0;
    while k < 5 {
        table[k] = BallIndices::new(false, k, 2, [0, 1]);
        table[5 + k] = BallIndices::new(true, k + 1, 4, [2, 3]);
        table[10 + k] = BallIndices::new(true, k + 1, 4, [0, 1]);
        k += 1;
    }
    table
};

/// Runs `$body` once per planar ball of `$fast` at the sizes `$d`, with `$i` its index,
/// `$ball` the [`PlanarBall`] and `$ix` its [`BallIndices`]: unrolled, with `$i` and `$ix`
/// constants, where the balls are [`PAPER_BALLS`] (and `$d` the paper's sizes), else a loop.
macro_rules! for_each_ball {
    ($fast:expr, $d:expr, |$i:ident, $ball:ident, $ix:ident| $body:block) => {
        if let Some(balls) = $fast.paper_balls($d) {
            for_each_ball!(@unrolled balls, $i, $ball, $ix, $body;
                0 1 2 3 4 5 6 7 8 9 10 11 12 13 14);
        } else {
            for ($i, $ball) in $fast.planar_balls($d).iter().enumerate() {
                let $ix = $ball.indices;
                $body
            }
        }
    };
    (@unrolled $balls:ident, $i:ident, $ball:ident, $ix:ident, $body:block; $($n:literal)*) => {
        $({
            let $i: usize = $n;
            let $ball = &$balls[$i];
            let $ix = $crate::fast::constraints::PAPER_BALLS[$i];
            $body
        })*
    };
}
pub(super) use for_each_ball;

// `for_each_ball!` unrolls over the literals 0 to 14: one per ball of `PAPER_BALLS`.
const _: () = assert!(PAPER_BALL_COUNT == 15);

/// Whether this thread runs the balls' loops even at the paper's layout (tests compare the two;
/// outside tests always false).
#[cfg(not(test))]
#[inline(always)]
fn loops_only() -> bool {
    false
}

#[cfg(test)]
thread_local! {
    pub(crate) static LOOPS_ONLY: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

#[cfg(test)]
fn loops_only() -> bool {
    LOOPS_ONLY.get()
}

/// The hard constraints of a spec, stage by stage: `c(v) ≤ 0` with the indices and centres of
/// each one's entries in `con_idx` and `con_centre` (its `span`).
#[derive(Debug, Default)]
pub(super) struct ConstraintSet {
    pub(super) constraints: Vec<Constraint>,
    pub(super) con_idx: Vec<usize>,
    pub(super) con_centre: Vec<f64>,
}

impl ConstraintSet {
    /// One constraint per hard constraint and stage (inputs `0..N`, states `1..=N`), one per
    /// finite bound for the boxes.
    pub(super) fn new(hard: &[HardConstraint], nu: usize, n: usize) -> Self {
        let mut set = Self::default();
        for h in hard {
            match h {
                HardConstraint::InputNorm { max } => {
                    let idx: Vec<usize> = (0..nu).collect();
                    for k in 0..n {
                        set.push(k, false, Kind::ball(*max), &idx, &vec![0.0; nu]);
                    }
                }
                HardConstraint::StateNorm {
                    indices,
                    center,
                    radius,
                } => {
                    for k in 1..=n {
                        set.push(k, true, Kind::ball(*radius), indices, center);
                    }
                }
                HardConstraint::InputBox { lower, upper } => {
                    set.push_box(0..n, false, lower, upper);
                }
                HardConstraint::StateBox { lower, upper } => {
                    set.push_box(1..n + 1, true, lower, upper);
                }
            }
        }
        set
    }

    fn push(&mut self, stage: usize, on_state: bool, kind: Kind, idx: &[usize], centre: &[f64]) {
        let start = self.con_idx.len();
        self.con_idx.extend_from_slice(idx);
        self.con_centre.extend_from_slice(centre);
        self.constraints.push(Constraint {
            stage,
            on_state,
            kind,
            span: (start, self.con_idx.len()),
        });
    }

    /// A box's finite bounds on every stage of `stages`, entry by entry, the upper bound first.
    fn push_box(&mut self, stages: Range<usize>, on_state: bool, lower: &[f64], upper: &[f64]) {
        for k in stages {
            for (i, (lo, hi)) in lower.iter().zip(upper).enumerate() {
                for (finite, sign, bound) in
                    [(hi.is_finite(), 1.0, *hi), (lo.is_finite(), -1.0, *lo)]
                {
                    if finite {
                        self.push(k, on_state, Kind::Linear { sign, bound }, &[i], &[0.0]);
                    }
                }
            }
        }
    }
}

impl PlanarBall {
    /// `constraints` as planar balls, when every one is a ball on two entries.
    pub(super) fn all_of(
        constraints: &[Constraint],
        con_idx: &[usize],
        con_centre: &[f64],
        nx: usize,
        nu: usize,
    ) -> Option<Vec<Self>> {
        constraints
            .iter()
            .map(|con| match con.kind {
                Kind::Ball { radius, inv_radius } if con.span.1 - con.span.0 == 2 => {
                    let (lo, dim) = (con.span.0, if con.on_state { nx } else { nu });
                    let idx = [con_idx[lo], con_idx[lo + 1]];
                    Some(PlanarBall {
                        indices: BallIndices::new(con.on_state, con.stage, dim, idx),
                        centre: [con_centre[lo], con_centre[lo + 1]],
                        inv_radius,
                        radius_sq: radius * radius,
                        half_inv_radius: 0.5 * inv_radius,
                    })
                }
                _ => None,
            })
            .collect::<Option<Vec<_>>>()
    }
}

impl FastMpc {
    /// The constraints the general loops handle: none when [`Self::planar`] holds them all.
    #[inline(always)]
    pub(super) fn general_constraints(&self) -> &[Constraint] {
        if self.planar.is_some() {
            &[]
        } else {
            &self.constraints
        }
    }

    /// [`Self::planar`]'s balls (all `d.m` constraints), or none.
    #[inline(always)]
    pub(super) fn planar_balls(&self, d: Dims) -> &[PlanarBall] {
        match &self.planar {
            Some(balls) => &balls[..d.m],
            None => &[],
        }
    }

    /// [`Self::planar`]'s balls where they are [`PAPER_BALLS`] and `d` the paper's sizes (a
    /// constant test in the paper's copy of the iteration, but for the flag).
    #[inline(always)]
    pub(super) fn paper_balls(&self, d: Dims) -> Option<&[PlanarBall; PAPER_BALL_COUNT]> {
        match &self.planar {
            Some(balls) if self.paper_layout && d == PAPER_DIMS && !loops_only() => {
                balls.as_slice().try_into().ok()
            }
            _ => None,
        }
    }

    /// The local variable of constraint `con`: `x_k` or `u_k`.
    #[inline(always)]
    pub(super) fn local<'a>(
        &self,
        d: Dims,
        con: &Constraint,
        x: &'a [f64],
        u: &'a [f64],
    ) -> &'a [f64] {
        let (nx, nu) = (d.nx, d.nu);
        if con.on_state {
            &x[con.stage * nx..(con.stage + 1) * nx]
        } else {
            &u[con.stage * nu..(con.stage + 1) * nu]
        }
    }

    /// Slacks `s = −c − backoff` at `(u, x)`; with `grad`, also the local constraint gradients.
    #[inline(always)]
    pub(super) fn slacks(
        &self,
        d: Dims,
        u: &[f64],
        x: &[f64],
        backoff: &[f64],
        s: &mut [f64],
        mut grad: Option<&mut [f64]>,
    ) {
        if self.planar.is_some() {
            // Lengths from `d`: constants at the paper's sizes, so that with the paper's
            // constant indices no bound is checked.
            let stage_len = (d.n + 1) * d.nx;
            let (u, x) = (&u[..d.nv], &x[..stage_len]);
            let (s, backoff) = (&mut s[..d.m], &backoff[..d.m]);
            let mut grad = grad.map(|g| &mut g[..2 * d.m]);
            for_each_ball!(self, d, |i, ball, ix| {
                // `c` as in the general loop below.
                let v = if ix.on_state { x } else { u };
                let d0 = v[ix.at[0]] - ball.centre[0];
                let d1 = v[ix.at[1]] - ball.centre[1];
                let c = (d0 * d0 + d1 * d1 - ball.radius_sq) * ball.half_inv_radius;
                if let Some(g) = grad.as_deref_mut() {
                    g[2 * i] = d0 * ball.inv_radius;
                    g[2 * i + 1] = d1 * ball.inv_radius;
                }
                s[i] = -(c + backoff[i]);
            });
            return;
        }
        for (i, con) in self.constraints.iter().enumerate() {
            let v = self.local(d, con, x, u);
            let (lo, hi) = con.span;
            let c = match con.kind {
                Kind::Ball { radius, inv_radius } => {
                    let mut sq = 0.0;
                    for j in lo..hi {
                        let d = v[self.con_idx[j]] - self.con_centre[j];
                        sq += d * d;
                        if let Some(g) = grad.as_deref_mut() {
                            g[j] = d * inv_radius;
                        }
                    }
                    (sq - radius * radius) * (0.5 * inv_radius)
                }
                Kind::Linear { sign, bound } => {
                    if let Some(g) = grad.as_deref_mut() {
                        g[lo] = sign;
                    }
                    sign * (v[self.con_idx[lo]] - bound)
                }
            };
            s[i] = -(c + backoff[i]);
        }
    }

    /// The full constraint Jacobian into `jac` (`m × nv`, row-major) from the local constraint
    /// gradients `con_grad` (flat by span).
    pub(super) fn jacobian(&self, con_grad: &[f64], jac: &mut [f64]) {
        let (nx, nu, nv) = (self.model.nx, self.model.nu, self.nv);
        jac.fill(0.0);
        for (i, con) in self.constraints.iter().enumerate() {
            let row = &mut jac[i * nv..(i + 1) * nv];
            for j in con.span.0..con.span.1 {
                let (idx, g) = (self.con_idx[j], con_grad[j]);
                if con.on_state {
                    let sk = &self.sens_flat[con.stage * nx * nv..(con.stage + 1) * nx * nv];
                    for (o, s) in row.iter_mut().zip(&sk[idx * nv..(idx + 1) * nv]) {
                        *o += g * s;
                    }
                } else {
                    row[con.stage * nu + idx] += g;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use crate::fast::FastMpc;
    use crate::{DoubleIntegratorParams, MpcInput, MpcSolver, WarmStart};

    /// The planar-ball loops against the general ones: the same iterates to the bit, on
    /// tracking and shielding problems, cold and warm.
    #[test]
    fn planar_ball_loops_match_the_general_ones() {
        use crate::problem_file::{ProblemKind, random_problems};
        let params = DoubleIntegratorParams::predator();
        for kind in [ProblemKind::Tracking, ProblemKind::Shield] {
            let spec = match kind {
                ProblemKind::Tracking => params.tracking_spec(1, 3),
                ProblemKind::Shield => params.shielding_spec(1, 3),
            }
            .unwrap();
            let mut planar = FastMpc::new(spec).unwrap();
            assert!(
                planar.planar.as_ref().is_some_and(|b| b.len() == 15),
                "the paper's 15 hard constraints are planar balls"
            );
            let mut general = planar.clone();
            general.planar = None;
            for problem in random_problems(kind, 40, 11).problems {
                let reference = problem.reference().unwrap();
                let keep_outs = problem.keep_outs();
                for warm_start in [WarmStart::Cold, WarmStart::ShiftPrevious] {
                    let input = MpcInput {
                        initial_state: &problem.x0,
                        reference: &reference,
                        keep_outs: &keep_outs,
                        warm_start,
                    };
                    let (a, b) = (
                        planar.solve(&input).unwrap(),
                        general.solve(&input).unwrap(),
                    );
                    assert_eq!(a.inputs, b.inputs, "{kind:?}, {warm_start:?}");
                    assert_eq!(a.solver_iterations, b.solver_iterations);
                    assert_eq!(a.status, b.status);
                }
            }
        }
    }
}
