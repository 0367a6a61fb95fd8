//! Adam with global gradient-norm clipping, written out so that its moments can be saved in a
//! checkpoint (tch's optimisers keep their state inside libtorch, out of reach of a save).

use tch::{Kind, Tensor};

use crate::LearnError;

/// Adam over a fixed, ordered set of named parameters.
#[derive(Debug)]
pub struct Adam {
    params: Vec<(String, Tensor)>,
    first_moments: Vec<Tensor>,
    second_moments: Vec<Tensor>,
    steps: i64,
    lr: f64,
    eps: f64,
}

const BETA1: f64 = 0.9;
const BETA2: f64 = 0.999;

impl Adam {
    /// Adam on `params` (name, tensor with gradients), sorted by name.
    pub fn new(mut params: Vec<(String, Tensor)>, lr: f64, eps: f64) -> Self {
        params.sort_by(|a, b| a.0.cmp(&b.0));
        let zeros = |p: &(String, Tensor)| p.1.zeros_like().detach();
        Self {
            first_moments: params.iter().map(zeros).collect(),
            second_moments: params.iter().map(zeros).collect(),
            params,
            steps: 0,
            lr,
            eps,
        }
    }

    /// Clears the gradients.
    pub fn zero_grad(&mut self) {
        for (_, p) in &mut self.params {
            let mut g = p.grad();
            if g.defined() {
                let _ = g.detach_().zero_();
            }
        }
    }

    /// Replaces every gradient by its sum over the ranks of `comm` (one reduction of all of
    /// them, in the parameters' order; a parameter without a gradient contributes zeros).
    ///
    /// # Errors
    /// libtorch failed to copy the gradients.
    pub fn all_reduce_grads(&mut self, comm: &dyn crate::Communicator) -> Result<(), LearnError> {
        let mut flat = Vec::new();
        for (_, p) in &self.params {
            let g = p.grad();
            if g.defined() {
                flat.extend(Vec::<f32>::try_from(&g.flatten(0, -1))?);
            } else {
                flat.extend(std::iter::repeat_n(0.0, p.numel()));
            }
        }
        comm.all_reduce_sum_f32(&mut flat);
        let mut at = 0;
        tch::no_grad(|| {
            for (_, p) in &self.params {
                let n = p.numel();
                let mut g = p.grad();
                if g.defined() {
                    let summed = Tensor::from_slice(&flat[at..at + n])
                        .view(g.size().as_slice())
                        .to_device(g.device());
                    g.copy_(&summed);
                }
                at += n;
            }
        });
        Ok(())
    }

    /// The parameters, flattened one after the other in their order (by name).
    ///
    /// # Errors
    /// libtorch failed to copy them.
    pub fn flat_params(&self) -> Result<Vec<f32>, LearnError> {
        let mut flat = Vec::new();
        for (_, p) in &self.params {
            flat.extend(Vec::<f32>::try_from(&p.detach().flatten(0, -1))?);
        }
        Ok(flat)
    }

    /// The sum of all parameters, in f64 (a fingerprint of the parameters).
    pub fn param_sum(&self) -> f64 {
        tch::no_grad(|| {
            self.params
                .iter()
                .map(|(_, p)| p.sum(Kind::Double).double_value(&[]))
                .sum()
        })
    }

    /// Scales the gradients so that their global norm is at most `max_norm` (`0`: no
    /// clipping); returns the norm before clipping.
    pub fn clip_grad_norm(&mut self, max_norm: f64) -> f64 {
        let norm = tch::no_grad(|| {
            let mut total = Tensor::zeros([], (Kind::Float, self.device()));
            for (_, p) in &self.params {
                let g = p.grad();
                if g.defined() {
                    total += g.square().sum(Kind::Float);
                }
            }
            total.sqrt().double_value(&[])
        });
        if max_norm > 0.0 && norm.is_finite() && norm > max_norm {
            let scale = max_norm / (norm + 1e-6);
            tch::no_grad(|| {
                for (_, p) in &self.params {
                    let mut g = p.grad();
                    if g.defined() {
                        let _ = g.g_mul_scalar_(scale);
                    }
                }
            });
        }
        norm
    }

    /// One Adam step with the current gradients (parameters without one are left alone).
    pub fn step(&mut self) {
        self.steps += 1;
        let t = self.steps as i32;
        let bias1 = 1.0 - BETA1.powi(t);
        let bias2 = 1.0 - BETA2.powi(t);
        let step_size = self.lr / bias1;
        tch::no_grad(|| {
            for (((_, p), m), v) in self
                .params
                .iter_mut()
                .zip(&mut self.first_moments)
                .zip(&mut self.second_moments)
            {
                let g = p.grad();
                if !g.defined() {
                    continue;
                }
                let _ = m.g_mul_scalar_(BETA1);
                let _ = m.g_add_(&(&g * (1.0 - BETA1)));
                let _ = v.g_mul_scalar_(BETA2);
                let _ = v.g_add_(&(g.square() * (1.0 - BETA2)));
                let denominator = (&*v / bias2).sqrt() + self.eps;
                let _ = p.g_sub_(&(&*m / denominator * step_size));
            }
        });
    }

    /// Steps taken so far.
    #[cfg(test)]
    pub fn steps(&self) -> i64 {
        self.steps
    }

    fn device(&self) -> tch::Device {
        self.params
            .first()
            .map_or(tch::Device::Cpu, |(_, p)| p.device())
    }

    /// The optimiser's state as named tensors (`prefix.m.NAME`, `prefix.v.NAME`, `prefix.steps`).
    pub fn state(&self, prefix: &str) -> Vec<(String, Tensor)> {
        let mut out = Vec::with_capacity(2 * self.params.len() + 1);
        for (((name, _), m), v) in self
            .params
            .iter()
            .zip(&self.first_moments)
            .zip(&self.second_moments)
        {
            out.push((format!("{prefix}.m.{name}"), m.to_device(tch::Device::Cpu)));
            out.push((format!("{prefix}.v.{name}"), v.to_device(tch::Device::Cpu)));
        }
        out.push((format!("{prefix}.steps"), Tensor::from_slice(&[self.steps])));
        out
    }

    /// Restores a state written by [`state`](Self::state).
    ///
    /// # Errors
    /// A missing tensor or one of the wrong shape, described.
    pub fn load_state(
        &mut self,
        prefix: &str,
        tensors: &std::collections::HashMap<String, Tensor>,
    ) -> Result<(), String> {
        let get = |key: String, like: &Tensor| -> Result<Tensor, String> {
            let t = tensors
                .get(&key)
                .ok_or_else(|| format!("missing tensor `{key}`"))?;
            if t.size() != like.size() {
                return Err(format!(
                    "tensor `{key}` has shape {:?}, expected {:?}",
                    t.size(),
                    like.size()
                ));
            }
            Ok(t.to_device(like.device()))
        };
        for (((name, _), m), v) in self
            .params
            .iter()
            .zip(&mut self.first_moments)
            .zip(&mut self.second_moments)
        {
            let new_m = get(format!("{prefix}.m.{name}"), m)?;
            let new_v = get(format!("{prefix}.v.{name}"), v)?;
            *m = new_m;
            *v = new_v;
        }
        let key = format!("{prefix}.steps");
        let steps = tensors
            .get(&key)
            .ok_or_else(|| format!("missing tensor `{key}`"))?;
        self.steps = steps.int64_value(&[0]);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn minimises_a_quadratic_and_clips() {
        let x = Tensor::from_slice(&[3.0_f32, -2.0]).set_requires_grad(true);
        let mut adam = Adam::new(vec![("x".into(), x.shallow_clone())], 0.1, 1e-8);
        for _ in 0..500 {
            adam.zero_grad();
            let loss = (&x * &x).sum(Kind::Float);
            loss.backward();
            adam.step();
        }
        let v = Vec::<f32>::try_from(&x).unwrap();
        assert!(v.iter().all(|x| x.abs() < 1e-2), "{v:?}");
        // The first Adam step moves every coordinate by about lr, whatever the gradient scale.
        let y = Tensor::from_slice(&[1.0_f32, 1.0]).set_requires_grad(true);
        let mut adam = Adam::new(vec![("y".into(), y.shallow_clone())], 0.01, 1e-8);
        (&y * Tensor::from_slice(&[1000.0_f32, 0.001]))
            .sum(Kind::Float)
            .backward();
        let norm = adam.clip_grad_norm(1.0);
        assert!((norm - 1000.0).abs() < 1e-2);
        let g = Vec::<f32>::try_from(&y.grad()).unwrap();
        assert!(
            ((g[0] * g[0] + g[1] * g[1]).sqrt() - 1.0).abs() < 1e-4,
            "{g:?}"
        );
        adam.step();
        let v = Vec::<f32>::try_from(&y).unwrap();
        assert!(
            (v[0] - 0.99).abs() < 1e-4 && (v[1] - 0.99).abs() < 1e-3,
            "{v:?}"
        );
        // A limit of 0 measures the norm and clips nothing.
        adam.zero_grad();
        (&y * Tensor::from_slice(&[1000.0_f32, 0.001]))
            .sum(Kind::Float)
            .backward();
        let norm = adam.clip_grad_norm(0.0);
        assert!((norm - 1000.0).abs() < 1e-2);
        let g = Vec::<f32>::try_from(&y.grad()).unwrap();
        assert!(
            (g[0] - 1000.0).abs() < 1e-3 && (g[1] - 0.001).abs() < 1e-6,
            "{g:?}"
        );
    }
}
