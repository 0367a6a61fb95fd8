//! Generalised advantage estimation over one agent's sequence of steps.

/// How a step ended its episode, if it did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum StepEnd {
    /// The episode goes on: bootstrap from the next step's value.
    Continues,
    /// The episode terminated (a terminal state): no bootstrap.
    Terminated,
    /// The episode was cut (time limit or the end of the rollout): bootstrap from this value of
    /// the state reached.
    Truncated(f32),
}

/// Advantages and returns `(A_t, A_t + V_t)` of one sequence by GAE(λ): `rewards[t]`,
/// `values[t] = V(s_t)` and `ends[t]` per step, in order. The last step must not be
/// [`StepEnd::Continues`] (a rollout's last step is truncated with the value of the state it
/// reached).
pub fn gae(
    rewards: &[f32],
    values: &[f32],
    ends: &[StepEnd],
    gamma: f64,
    lambda: f64,
    advantages: &mut [f32],
    returns: &mut [f32],
) {
    let n = rewards.len();
    let mut next_advantage = 0.0_f64;
    for t in (0..n).rev() {
        let v = f64::from(values[t]);
        let (next_value, carry) = match ends[t] {
            StepEnd::Continues if t + 1 < n => (f64::from(values[t + 1]), 1.0),
            StepEnd::Continues | StepEnd::Terminated => (0.0, 0.0),
            StepEnd::Truncated(bootstrap) => (f64::from(bootstrap), 0.0),
        };
        let delta = f64::from(rewards[t]) + gamma * next_value - v;
        let a = delta + gamma * lambda * carry * next_advantage;
        advantages[t] = a as f32;
        returns[t] = (a + v) as f32;
        next_advantage = a;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_a_hand_computation() {
        // Episode 1: steps 0, 1, terminated at 1. Episode 2: steps 2, 3, cut at 3 with V = 2.
        let rewards = [1.0, 2.0, 0.5, -1.0];
        let values = [0.5, 1.0, 1.5, 0.0];
        let ends = [
            StepEnd::Continues,
            StepEnd::Terminated,
            StepEnd::Continues,
            StepEnd::Truncated(2.0),
        ];
        let (g, l) = (0.9, 0.8);
        let mut adv = [0.0; 4];
        let mut ret = [0.0; 4];
        gae(&rewards, &values, &ends, g, l, &mut adv, &mut ret);
        // By hand:
        let d1 = 2.0 - 1.0; // r1 − V1, terminal
        let d0 = 1.0 + 0.9 * 1.0 - 0.5; // r0 + γ V1 − V0
        let a1 = d1;
        let a0 = d0 + 0.9 * 0.8 * a1;
        let d3 = -1.0 + 0.9 * 2.0 - 0.0; // bootstrap from the truncation value
        let d2 = 0.5 + 0.9 * 0.0 - 1.5;
        let a3 = d3;
        let a2 = d2 + 0.9 * 0.8 * a3;
        let expected = [a0, a1, a2, a3];
        for t in 0..4 {
            assert!(
                (f64::from(adv[t]) - expected[t]).abs() < 1e-6,
                "t = {t}: {adv:?}"
            );
            assert!((ret[t] - (adv[t] + values[t])).abs() < 1e-6);
        }
    }

    #[test]
    fn lambda_one_gives_discounted_returns_and_zero_gives_td_errors() {
        let rewards = [1.0, 1.0, 1.0];
        let values = [0.3, -0.2, 0.7];
        let ends = [StepEnd::Continues, StepEnd::Continues, StepEnd::Terminated];
        let mut adv = [0.0; 3];
        let mut ret = [0.0; 3];
        gae(&rewards, &values, &ends, 0.5, 1.0, &mut adv, &mut ret);
        assert!((ret[0] - (1.0 + 0.5 + 0.25)).abs() < 1e-6, "{ret:?}");
        gae(&rewards, &values, &ends, 0.5, 0.0, &mut adv, &mut ret);
        assert!((adv[0] - (1.0 + 0.5 * -0.2 - 0.3)).abs() < 1e-6, "{adv:?}");
    }
}
