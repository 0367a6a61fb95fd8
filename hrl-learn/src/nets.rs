//! The networks: a multi-layer perceptron with orthogonal initialisation, the parameter-shared
//! actor on local observations and the centralised critic on the global state.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use tch::nn::{self, Module};
use tch::{Device, Tensor};

use crate::{Activation, WeightInit};

/// How an [`Mlp`]'s weights start: the scheme, the gain (orthogonal) or row norm (normc) of
/// the output layer, and the seed of the random matrices.
#[derive(Debug, Clone, Copy)]
pub struct Init {
    /// Orthogonal or normc.
    pub weights: WeightInit,
    /// Gain (orthogonal) or row norm (normc) of the output layer.
    pub out_gain: f64,
    /// Seed of the random matrices.
    pub seed: u64,
}

/// A multi-layer perceptron: linear layers with `activation` between them, initialised by
/// `init` (orthogonal: gain √2 for ReLU and 5/3 for tanh on hidden layers, `out_gain` on the
/// last; normc: each unit's incoming weights a Gaussian vector of norm 1 on hidden layers and
/// `out_gain` on the last), biases zero. The random matrices come from a generator seeded with
/// `seed`, not from libtorch's global one, so that concurrent learners in one process stay
/// reproducible.
#[derive(Debug)]
pub struct Mlp {
    layers: Vec<nn::Linear>,
    activation: Activation,
}

impl Mlp {
    /// Layers `input → hidden… → output` under `path`.
    pub fn new(
        path: &nn::Path<'_>,
        input: usize,
        hidden: &[usize],
        output: usize,
        activation: Activation,
        init: Init,
    ) -> Self {
        let Init {
            weights: init,
            out_gain,
            seed,
        } = init;
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let hidden_gain = match (init, activation) {
            (WeightInit::Normc, _) => 1.0,
            (WeightInit::Orthogonal, Activation::Relu) => std::f64::consts::SQRT_2,
            (WeightInit::Orthogonal, Activation::Tanh) => 5.0 / 3.0,
        };
        let mut layers = Vec::with_capacity(hidden.len() + 1);
        let mut width = input as i64;
        for (i, &h) in hidden.iter().chain(std::iter::once(&output)).enumerate() {
            let gain = if i == hidden.len() {
                out_gain
            } else {
                hidden_gain
            };
            let config = nn::LinearConfig {
                ws_init: nn::Init::Const(0.0),
                bs_init: Some(nn::Init::Const(0.0)),
                bias: true,
            };
            let mut layer = nn::linear(path / format!("layer{i}"), width, h as i64, config);
            let weights = match init {
                WeightInit::Orthogonal => orthogonal(h, width as usize, gain, &mut rng),
                WeightInit::Normc => normc(h, width as usize, gain, &mut rng),
            };
            let weights = weights.to_device(layer.ws.device());
            tch::no_grad(|| layer.ws.copy_(&weights));
            layers.push(layer);
            width = h as i64;
        }
        Self { layers, activation }
    }
}

impl Module for Mlp {
    fn forward(&self, xs: &Tensor) -> Tensor {
        let mut x = xs.shallow_clone();
        let last = self.layers.len() - 1;
        for (i, layer) in self.layers.iter().enumerate() {
            x = layer.forward(&x);
            if i < last {
                x = match self.activation {
                    Activation::Relu => x.relu(),
                    Activation::Tanh => x.tanh(),
                };
            }
        }
        x
    }
}

/// A `rows × cols` matrix with orthonormal rows or columns (whichever are fewer), times
/// `gain`: the Q factor of a Gaussian matrix with the signs of R's diagonal folded in
/// (Saxe et al.), the Gaussian entries drawn from `rng`.
pub fn orthogonal(rows: usize, cols: usize, gain: f64, rng: &mut ChaCha8Rng) -> Tensor {
    let data: Vec<f32> = (0..rows * cols)
        .map(|_| StandardNormal.sample(rng))
        .collect();
    let flat = Tensor::from_slice(&data).view([rows as i64, cols as i64]);
    let tall = if rows < cols { flat.t_copy() } else { flat };
    let (q, r) = Tensor::linalg_qr(&tall, "reduced");
    let q = q * r.diag(0).sign();
    let q = if rows < cols { q.t_copy() } else { q };
    (q * gain).contiguous()
}

/// A `rows × cols` matrix whose rows are Gaussian vectors scaled to norm `gain` (RLlib's
/// `normc_initializer` for a torch weight `[out, in]`: each output unit's incoming weights),
/// the entries drawn from `rng`.
pub fn normc(rows: usize, cols: usize, gain: f64, rng: &mut ChaCha8Rng) -> Tensor {
    let mut data: Vec<f32> = (0..rows * cols)
        .map(|_| StandardNormal.sample(rng))
        .collect();
    for row in data.chunks_exact_mut(cols.max(1)) {
        let norm = row
            .iter()
            .map(|v| f64::from(*v).powi(2))
            .sum::<f64>()
            .sqrt();
        let scale = if norm > 0.0 { gain / norm } else { 0.0 };
        for v in row {
            *v = (f64::from(*v) * scale) as f32;
        }
    }
    Tensor::from_slice(&data).view([rows as i64, cols as i64])
}

/// Copies `data` (`rows × cols`, row-major) to a float tensor on `device`.
pub fn matrix(data: &[f32], rows: usize, cols: usize, device: Device) -> Tensor {
    Tensor::from_slice(data)
        .view([rows as i64, cols as i64])
        .to_device(device)
}

/// Copies a float tensor to a `Vec<f32>` on the CPU (flattened).
///
/// # Errors
/// A tensor that is not a float tensor.
pub fn to_vec(tensor: &Tensor) -> Result<Vec<f32>, tch::TchError> {
    Vec::<f32>::try_from(
        tensor
            .to_device(Device::Cpu)
            .to_kind(tch::Kind::Float)
            .flatten(0, -1),
    )
}

/// libtorch's intra-op thread count for a scope: set by [`TorchThreads::limit`], restored
/// to what it was when dropped.
#[derive(Debug)]
pub(crate) struct TorchThreads {
    previous: i32,
}

impl TorchThreads {
    /// Sets `threads` intra-op threads until the guard drops; `0` changes nothing.
    pub(crate) fn limit(threads: usize) -> Option<Self> {
        if threads == 0 {
            return None;
        }
        let previous = tch::get_num_threads();
        tch::set_num_threads(i32::try_from(threads).unwrap_or(i32::MAX));
        Some(Self { previous })
    }
}

impl Drop for TorchThreads {
    fn drop(&mut self) {
        tch::set_num_threads(self.previous);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn orthogonal_init_has_orthonormal_rows_or_columns_and_is_seeded() {
        for (rows, cols) in [(8, 3), (3, 8), (5, 5)] {
            let mut rng = ChaCha8Rng::seed_from_u64(4);
            let w = orthogonal(rows, cols, 2.0, &mut rng);
            let gram = if rows < cols {
                w.mm(&w.t_copy())
            } else {
                w.t_copy().mm(&w)
            };
            let n = rows.min(cols) as i64;
            let eye = Tensor::eye(n, (tch::Kind::Float, Device::Cpu)) * 4.0;
            let err = (gram - eye).abs().max().double_value(&[]);
            assert!(err < 1e-4, "{rows}×{cols}: {err}");
            let mut again = ChaCha8Rng::seed_from_u64(4);
            assert!(w.equal(&orthogonal(rows, cols, 2.0, &mut again)));
        }
    }

    #[test]
    fn normc_rows_have_the_gain_as_norm_and_are_seeded() {
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let w = normc(6, 9, 0.5, &mut rng);
        let norms = Vec::<f32>::try_from(
            w.pow_tensor_scalar(2)
                .sum_dim_intlist(1, false, tch::Kind::Float)
                .sqrt(),
        )
        .unwrap();
        assert_eq!(norms.len(), 6);
        assert!(norms.iter().all(|n| (n - 0.5).abs() < 1e-5), "{norms:?}");
        let mut again = ChaCha8Rng::seed_from_u64(4);
        assert!(w.equal(&normc(6, 9, 0.5, &mut again)));
        // Not all rows alike: a Gaussian direction each.
        let gram = w.mm(&w.t_copy());
        assert!(gram.double_value(&[0, 1]).abs() < 0.2);
    }

    #[test]
    fn torch_threads_are_restored_when_the_guard_drops() {
        let before = tch::get_num_threads();
        {
            let _guard = TorchThreads::limit(1);
            assert_eq!(tch::get_num_threads(), 1);
        }
        assert_eq!(tch::get_num_threads(), before);
        assert!(TorchThreads::limit(0).is_none());
        assert_eq!(tch::get_num_threads(), before);
    }
}
