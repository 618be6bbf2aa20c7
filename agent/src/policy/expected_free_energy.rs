//! Acting to find out where one is (beyond the thesis, whose last chapter
//! names it as the next step): choose the move of least expected free
//! energy over the global mode's hypotheses, pymdp's control step on a
//! continuous generative model.
//!
//! The belief is the hypotheses' mixture `q(k) = w_k` at their poses `mu_k`
//! ([`crate::hypothesis_weights`]: each weight its likelihood under the
//! calibrated noise model). A candidate move `a` (metres, and radians for a
//! heading) moves every hypothesis to `mu_k + a` (the position kept in the
//! area, where the walls stop the robot), and the decoder predicts its frame
//! `g_k^a = g(mu_k + a)`: the outcome under hypothesis `k` is
//! `o ~ N(g_k^a, s^2)` over `N / c` effective pixels (the noise model of
//! the weights, `ContextNoise`). The expected free energy of `a` is
//!
//! `G(a) = risk(a) + ambiguity(a)`
//!
//! - **risk**, the divergence of the predicted outcomes from the preferred
//!   one, the goal image `o*` (the preference `N(o*, s^2)` of the same
//!   noise model, scaled by [`EfeConfig::preference_precision`] `lambda`):
//!   `lambda sum_k w_k KL(N(g_k^a, s^2) | N(o*, s^2))
//!   = lambda sum_k w_k (N / c) MSE(g_k^a, o*) / 2 s^2`
//!   (the mixture's KL bounded by its components'); 0 without a goal (pure
//!   localization). With [`EfeConfig::goal_pose_sd_m`] `sd` the preference
//!   is over poses instead: the goal image is localized once by the global
//!   search (cached per goal image and decoder, as goal seeking does) to
//!   `mu_g`, and `risk = lambda sum_k w_k |mu_k + a - mu_g|^2 / 2 sd^2`
//!   (positions, metres), the expected surprise of the modes' next poses
//!   under `N(mu_g, sd^2)`. Far from the goal the frames there share
//!   little with the goal image, so its divergence says little about which
//!   way to go; the pose preference keeps pointing at it.
//! - **ambiguity**, minus the expected information gain about which
//!   hypothesis is true, the mutual information `I(k; o | a)` of the
//!   Gaussian mixture, estimated by its pairwise-distance form with the
//!   Bhattacharyya distance `B_ij = (N / c) MSE(g_i^a, g_j^a) / 8 s^2`
//!   (Kolchinsky and Tracey, 2017: a lower bound, exact when the
//!   predictions coincide or are far apart, in `[0, H(w)]`):
//!   `-I = sum_i w_i ln sum_j w_j exp(-B_ij)`, the predictions taken
//!   relative to the modes' predictions now (`g_k^a - g_k^0`): every mode
//!   explains the frame just seen, so where the decoder's predictions for
//!   them already disagree that is its own error, and only the change of
//!   their disagreement is something a move can show. With a noise variance that
//!   is the same for every pose, pymdp's ambiguity `E_q[H[p(o | k)]]` is the
//!   same for every action; what varies is the outcome entropy, and `-I` is
//!   their difference.
//!
//! The move of least `G` is taken (ties to the earlier candidate: standing
//! still comes first, so a resolved belief without a goal stays put). With
//! [`EfeConfig::horizon`] 2 or 3 a pruned tree search sums `G` along
//! sequences of moves (the classical, open-loop policy `G(pi) = sum_tau
//! G(pi, tau)` under the current weights), expanding the
//! [`EfeConfig::beam`] best nodes of each depth, and takes the first move of
//! the best sequence. Every depth is one decoder call on all its
//! (node x candidate x hypothesis) poses. When every candidate ties while
//! the modes disagree (nothing within the horizon tells them apart: aliased
//! views a few metres apart), standing still would never learn; the
//! candidates are then scored at the ends of straight lines of `k =
//! 2..=`[`EfeConfig::reach`] repeats (the open-loop policies "this move,
//! `k` times"), nearest first, and the first `k` that separates them
//! chooses. Hypotheses within
//! [`EfeConfig::merge_m`] of a heavier one are merged into its mode and
//! modes lighter than [`EfeConfig::min_weight`] left out, so the decoder
//! runs on the belief's modes, not on every duplicate.
//!
//! Navigation is the same rule with a goal: while the modes disagree the
//! information term breaks the tie between moves that serve one mode or
//! another; once they agree the risk leads to the goal image.

use candle_core::DType;

use super::{ActionSpace, Decision, Policy, PolicyInput};
use crate::config::ActionMode;
use crate::config::GlobalConfig;
use crate::error::{AgentError, Result};
use crate::free_energy::predict_images;
use crate::hypothesis_weights::HypothesisWeights;
use crate::perception::localize;
use crate::policy_rule::EfeConfig;
use crate::pose::{HEADING, POSITION, PoseSpace};
use crate::record::{CandidateRecord, EfeRecord, PolicyRecord};

/// One node of the tree search: where each mode would be, the summed `G`,
/// and the first move that led there.
struct Node<const D: usize> {
    first: usize,
    poses: Vec<[f64; D]>,
    g: f64,
}

/// The expected-free-energy policy (see the module docs).
#[derive(Debug, Clone)]
pub struct ExpectedFreeEnergy<const D: usize = 2> {
    space: ActionSpace<D>,
    config: EfeConfig,
    /// The goal image's localization settings (with a pose preference).
    global: GlobalConfig,
    /// The goal image's pose (normalised) with the image and context it is
    /// of.
    goal: Option<(Vec<f32>, usize, [f64; D])>,
    moves_m: Vec<[f64; D]>,
    /// `moves_m` normalised (as the action space clips them).
    moves: Vec<[f64; D]>,
    action: [f64; D],
}

impl<const D: usize> ExpectedFreeEnergy<D> {
    /// The policy over `space` (relative moves only) with `config`; a pose
    /// preference localizes the goal image with `global`'s search. Errors
    /// on an invalid config, candidates of another dimension than `D`, or
    /// an action space of absolute targets or drives.
    pub fn new(space: ActionSpace<D>, config: EfeConfig, global: GlobalConfig) -> Result<Self> {
        if space.mode != ActionMode::Delta {
            return Err(AgentError::Invalid(format!(
                "the expected-free-energy policy moves by relative steps: it needs \
                 action_mode = delta, not {:?}",
                space.mode
            )));
        }
        let moves_m = config.moves::<D>()?;
        let (w, h) = space.area.extent();
        let moves = moves_m
            .iter()
            .map(|m| {
                let mut d = *m;
                d[0] /= w;
                d[1] /= h;
                space.delta(d).0
            })
            .collect();
        Ok(Self {
            space,
            config,
            global,
            goal: None,
            moves_m,
            moves,
            action: PoseSpace::<D>::centre(),
        })
    }

    /// The belief's modes (normalised poses) and their weights, summing to 1.
    fn modes(&self, beliefs: &[[f64; D]], w: &HypothesisWeights) -> (Vec<[f64; D]>, Vec<f64>) {
        let space = PoseSpace::<D>::new(self.space.area);
        let mut order: Vec<usize> = (0..beliefs.len()).collect();
        order.sort_by(|&a, &b| w.weights[b].total_cmp(&w.weights[a]));
        let mut modes: Vec<([f64; D], f64)> = Vec::new();
        for k in order {
            let (b, wk) = (beliefs[k], w.weights[k]);
            if wk <= 0.0 {
                continue;
            }
            let bm = space.denormalize(b);
            let near = modes.iter_mut().find(|(m, _)| {
                let d = PoseSpace::<D>::difference(space.denormalize(*m), bm);
                d[0].hypot(d[1]) < self.config.merge_m
                    && (D == POSITION || d[HEADING].abs() < self.config.merge_m)
            });
            match near {
                Some((_, mw)) => *mw += wk,
                None => modes.push((b, wk)),
            }
        }
        modes.retain(|(_, mw)| *mw >= self.config.min_weight);
        if modes.is_empty() {
            // Every mode below the floor: keep the heaviest hypothesis.
            let k = (0..beliefs.len())
                .max_by(|&a, &b| w.weights[a].total_cmp(&w.weights[b]))
                .unwrap_or(0);
            modes.push((beliefs[k], 1.0));
        }
        let total: f64 = modes.iter().map(|m| m.1).sum();
        modes.into_iter().map(|(m, mw)| (m, mw / total)).unzip()
    }

    /// `mu` after the normalised move `d`, its position kept in the area.
    fn moved(mu: [f64; D], d: [f64; D]) -> [f64; D] {
        let mut p = PoseSpace::<D>::translate(mu, d);
        for v in &mut p[..POSITION] {
            *v = v.clamp(0.0, 1.0);
        }
        p
    }

    /// Risk and ambiguity of each child of `nodes` (node-major, then
    /// candidate): one decoder call on every child's modes.
    fn score(
        &self,
        input: &PolicyInput<'_, D>,
        weights: &HypothesisWeights,
        w: &[f64],
        modes: &[[f64; D]],
        nodes: &[Node<D>],
        goal_pose: Option<[f64; D]>,
    ) -> Result<Vec<(f64, f64)>> {
        let poses: Vec<[f64; D]> = nodes
            .iter()
            .flat_map(|n| {
                self.moves
                    .iter()
                    .flat_map(move |d| n.poses.iter().map(move |p| Self::moved(*p, *d)))
            })
            .collect();
        self.score_poses(input, weights, w, modes, poses, goal_pose)
    }

    /// Risk and ambiguity of each child whose modes (in `w`'s order, `w.len()`
    /// per child) are at `poses`: one decoder call.
    fn score_poses(
        &self,
        input: &PolicyInput<'_, D>,
        weights: &HypothesisWeights,
        w: &[f64],
        modes: &[[f64; D]],
        poses: Vec<[f64; D]>,
        goal_pose: Option<[f64; D]>,
    ) -> Result<Vec<(f64, f64)>> {
        let m = w.len();
        let children = poses.len() / m.max(1);
        let no_goal = input.goal.is_none();
        if m == 1 && no_goal {
            // One mode and no preference: nothing to learn, nothing to seek.
            return Ok(vec![(0.0, 0.0); children]);
        }
        let y = predict_images(input.model, &poses)?
            .to_dtype(DType::F64)?
            .flatten_from(1)?;
        let pixels = y.dim(1)? as f64;
        let noise = &weights.noise;
        // Nats per unit of MSE of a KL between two outcomes' Gaussians.
        let kl_per_mse = noise.effective_pixels / (2.0 * noise.pixel_variance);
        let risk: Vec<f64> = match (input.goal, goal_pose, self.config.goal_pose_sd_m) {
            (None, ..) => vec![0.0; poses.len()],
            (Some(_), Some(g), Some(sd)) => {
                let space = PoseSpace::<D>::new(self.space.area);
                let gm = space.denormalize(g);
                poses
                    .iter()
                    .map(|p| {
                        let d = PoseSpace::<D>::difference(space.denormalize(*p), gm);
                        self.config.preference_precision * (d[0] * d[0] + d[1] * d[1])
                            / (2.0 * sd * sd)
                    })
                    .collect()
            }
            (Some(goal), ..) => {
                let g = goal.image().to_dtype(DType::F64)?.flatten_from(1)?;
                let d2 = y.broadcast_sub(&g)?.sqr()?.sum(1)?.to_vec1::<f64>()?;
                d2.iter()
                    .map(|s| self.config.preference_precision * kl_per_mse * s / pixels)
                    .collect()
            }
        };
        let gram = if m > 1 {
            // The modes' predictions now already disagree by the decoder's
            // own error (they all explain the frame just seen: its
            // information is in the weights): what a move can tell apart is
            // the change of their disagreement, so each child's predictions
            // are taken relative to the modes' predictions now.
            let now = predict_images(input.model, modes)?
                .to_dtype(DType::F64)?
                .flatten_from(1)?
                .unsqueeze(0)?;
            let yc = y.reshape((children, m, y.dim(1)?))?.broadcast_sub(&now)?;
            Some(yc.matmul(&yc.transpose(1, 2)?)?.to_vec3::<f64>()?)
        } else {
            None
        };
        Ok((0..children)
            .map(|c| {
                let risk: f64 = (0..m).map(|i| w[i] * risk[c * m + i]).sum();
                let ambiguity = match &gram {
                    None => 0.0,
                    Some(gram) => {
                        let g = &gram[c];
                        // Bhattacharyya distance of equal-variance Gaussians:
                        // a quarter of their KL.
                        let b = |i: usize, j: usize| {
                            let d2 = (g[i][i] + g[j][j] - 2.0 * g[i][j]).max(0.0);
                            0.25 * kl_per_mse * d2 / pixels
                        };
                        (0..m)
                            .map(|i| {
                                w[i] * (0..m).map(|j| w[j] * (-b(i, j)).exp()).sum::<f64>().ln()
                            })
                            .sum::<f64>()
                    }
                };
                (risk, ambiguity)
            })
            .collect())
    }
}

impl<const D: usize> ExpectedFreeEnergy<D> {
    /// The goal image's pose (normalised): its global localization, cached
    /// per image and context.
    fn goal_pose(
        &mut self,
        input: &PolicyInput<'_, D>,
        goal: &crate::observation::Goal,
    ) -> Result<[f64; D]> {
        let image = goal.image().flatten_all()?.to_vec1::<f32>()?;
        if let Some((i, c, p)) = &self.goal
            && *c == input.context
            && *i == image
        {
            return Ok(*p);
        }
        let p = localize::<D>(
            input.model,
            goal.image(),
            &self.global,
            self.global.goal_steps,
        )?
        .best_belief();
        self.goal = Some((image, input.context, p));
        Ok(p)
    }
}

/// The index of the least value, ties (within a relative `1e-9`) to the
/// earliest.
fn least(v: impl Iterator<Item = (usize, f64)> + Clone) -> Option<usize> {
    let min = v.clone().map(|(_, g)| g).fold(f64::INFINITY, f64::min);
    let tol = 1e-9 * (1.0 + min.abs());
    v.into_iter().find(|(_, g)| *g <= min + tol).map(|(i, _)| i)
}

impl<const D: usize> Policy<D> for ExpectedFreeEnergy<D> {
    fn reset(&mut self, action: [f64; D]) {
        self.action = action;
        self.goal = None;
    }

    fn act(&mut self, input: PolicyInput<'_, D>) -> Result<Decision<D>> {
        let weights = input.weights.ok_or_else(|| {
            AgentError::Invalid(
                "the expected-free-energy policy needs the global mode's weighted hypotheses"
                    .into(),
            )
        })?;
        let beliefs: Vec<[f64; D]> = input.percept.hypotheses.iter().map(|h| h.belief).collect();
        let (modes, w) = self.modes(&beliefs, weights);
        let goal_pose = match (input.goal, self.config.goal_pose_sd_m) {
            (Some(goal), Some(_)) => Some(self.goal_pose(&input, goal)?),
            _ => {
                self.goal = None;
                None
            }
        };
        let a = self.moves.len();
        let mut nodes = vec![Node {
            first: 0,
            poses: modes.clone(),
            g: 0.0,
        }];
        let mut first_step = Vec::new();
        let mut plan: Vec<Option<f64>> = vec![None; a];
        for depth in 1..=self.config.horizon {
            let scores = self.score(&input, weights, &w, &modes, &nodes, goal_pose)?;
            if depth == 1 {
                first_step.clone_from(&scores);
            }
            let mut children: Vec<Node<D>> = Vec::with_capacity(scores.len());
            for (ni, n) in nodes.iter().enumerate() {
                for (ci, d) in self.moves.iter().enumerate() {
                    let (r, amb) = scores[ni * a + ci];
                    children.push(Node {
                        first: if depth == 1 { ci } else { n.first },
                        poses: n.poses.iter().map(|p| Self::moved(*p, *d)).collect(),
                        g: n.g + r + amb,
                    });
                }
            }
            if depth == self.config.horizon {
                for c in &children {
                    let best = plan[c.first].map_or(c.g, |p| p.min(c.g));
                    plan[c.first] = Some(best);
                }
            } else {
                // Prune: expand the `beam` best (ties to the earlier).
                children.sort_by(|p, q| p.g.total_cmp(&q.g));
                children.truncate(self.config.beam);
                nodes = children;
            }
        }
        let candidates: Vec<CandidateRecord> = (0..a)
            .map(|i| {
                let (risk, ambiguity) = first_step[i];
                CandidateRecord {
                    move_m: self.moves_m[i].to_vec(),
                    risk,
                    ambiguity,
                    g: risk + ambiguity,
                    plan_g: (self.config.horizon > 1).then_some(plan[i]).flatten(),
                }
            })
            .collect();
        let chosen = if self.config.horizon == 1 {
            least(candidates.iter().map(|c| c.g).enumerate())
        } else {
            least(
                plan.iter()
                    .enumerate()
                    .filter_map(|(i, p)| p.map(|g| (i, g))),
            )
        };
        // Every candidate ties while the modes disagree: nothing within the
        // horizon tells them apart. Look further along straight lines (the
        // open-loop policies "this move, `k` times"), nearest first.
        let mut reach = None;
        let g_min = candidates.iter().map(|c| c.g).fold(f64::INFINITY, f64::min);
        let g_max = candidates
            .iter()
            .map(|c| c.g)
            .fold(f64::NEG_INFINITY, f64::max);
        let mut chosen = chosen;
        if w.len() > 1 && g_max - g_min <= 1e-6 * (1.0 + g_min.abs()) {
            for k in 2..=self.config.reach {
                let poses: Vec<[f64; D]> = self
                    .moves
                    .iter()
                    .flat_map(|d| {
                        modes
                            .iter()
                            .map(move |p| (0..k).fold(*p, |q, _| Self::moved(q, *d)))
                    })
                    .collect();
                let scores = self.score_poses(&input, weights, &w, &modes, poses, goal_pose)?;
                let g: Vec<f64> = scores.iter().map(|(r, a)| r + a).collect();
                let lo = g.iter().copied().fold(f64::INFINITY, f64::min);
                let hi = g.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                if hi - lo > 1e-6 * (1.0 + lo.abs()) {
                    chosen = least(g.iter().copied().enumerate());
                    reach = Some(k);
                    break;
                }
            }
        }
        let Some(chosen) = chosen.filter(|&i| candidates[i].g.is_finite()) else {
            return Ok(Decision {
                nonfinite: true,
                ..Decision::default()
            });
        };
        let (d, action) = self.space.delta(self.moves[chosen]);
        Ok(Decision {
            action: Some(action),
            nonfinite: false,
            motion: d,
            record: PolicyRecord {
                goal_belief_m: None,
                efe: Some(EfeRecord {
                    candidates,
                    chosen,
                    horizon: self.config.horizon,
                    reach,
                    modes: modes.len(),
                }),
            },
        })
    }

    fn action_state(&self) -> [f64; D] {
        self.action
    }

    fn clone_box(&self) -> Box<dyn Policy<D>> {
        Box::new(self.clone())
    }
}

#[cfg(test)]
mod tests {
    use aifnav_env::Area;
    use aifnav_nn::models::GenerativeModel;
    use candle_core::{Device, Tensor};

    use super::*;
    use crate::config::AgentConfig;
    use crate::context::ContextNoise;
    use crate::free_energy::FreeEnergy;
    use crate::observation::Goal;
    use crate::perception::{HypothesisPercept, Percept};
    use crate::policy_rule::MAX_HORIZON;

    /// Metres are normalised coordinates here.
    const UNIT: Area = Area {
        x: [0.0, 1.0],
        y: [0.0, 1.0],
    };

    /// An aliased analytic world: a texture of period 0.25 in `x` (poses
    /// 0.25 apart look the same) and, beyond `y > reveal_y`, four pixels
    /// that show `x` itself (an end of the pattern, seen only from there).
    struct Aliased {
        reveal_y: f64,
    }

    impl Aliased {
        fn image(&self, mu: [f64; 2]) -> Vec<f32> {
            let t = 2.0 * std::f64::consts::PI * 4.0 * mu[0];
            let end = if mu[1] > self.reveal_y { mu[0] } else { 0.0 };
            [t.sin(), t.cos(), end, end, end, end]
                .iter()
                .map(|&v| v as f32)
                .collect()
        }
    }

    impl GenerativeModel for Aliased {
        fn image_shape(&self) -> [usize; 3] {
            [1, 1, 6]
        }
        fn predict(&self, mu: &Tensor) -> aifnav_nn::error::Result<Tensor> {
            let rows = mu.to_dtype(DType::F64)?.to_vec2::<f64>()?;
            let data: Vec<f32> = rows.iter().flat_map(|r| self.image([r[0], r[1]])).collect();
            Ok(Tensor::from_vec(data, (rows.len(), 1, 1, 6), &Device::Cpu)?)
        }
        fn vjp(&self, _: &Tensor, _: &Tensor) -> aifnav_nn::error::Result<Tensor> {
            Err(AgentError::Invalid(
                "the policy never differentiates".into(),
            ))
        }
        fn jacobian(&self, _: &Tensor) -> aifnav_nn::error::Result<(Tensor, Tensor)> {
            Err(AgentError::Invalid(
                "the policy never differentiates".into(),
            ))
        }
    }

    fn noise() -> ContextNoise {
        ContextNoise {
            pixel_variance: 0.01,
            effective_pixels: 100.0,
            unknown_mse: f64::INFINITY,
        }
    }

    fn percept(beliefs: &[[f64; 2]]) -> Percept<2> {
        Percept {
            hypotheses: beliefs
                .iter()
                .map(|&b| HypothesisPercept {
                    prior: b,
                    belief: b,
                    free_energy: FreeEnergy::from_squared_errors(0.0, None, 6, &Default::default()),
                    mse: 0.01,
                    discarded: false,
                    resampled: false,
                })
                .collect(),
            best: 0,
            prediction: Tensor::zeros((1, 1, 1, 6), DType::F32, &Device::Cpu).unwrap(),
            goal_mse: None,
            sensory_gradient: None,
            linearisation: None,
            nonfinite: vec![],
            diverged: vec![],
        }
    }

    fn delta_space() -> ActionSpace<2> {
        ActionSpace::new(
            &AgentConfig::global().with_action_mode(ActionMode::Delta),
            UNIT,
        )
    }

    fn policy(config: EfeConfig) -> ExpectedFreeEnergy<2> {
        ExpectedFreeEnergy::new(delta_space(), config, GlobalConfig::default()).unwrap()
    }

    fn decide(
        p: &mut ExpectedFreeEnergy<2>,
        model: &dyn GenerativeModel,
        beliefs: &[[f64; 2]],
        goal: Option<&Goal>,
    ) -> (Decision<2>, EfeRecord) {
        let percept = percept(beliefs);
        let mse = vec![0.01; beliefs.len()];
        let w = HypothesisWeights::new(noise(), &mse, &vec![false; beliefs.len()]).unwrap();
        let d = p
            .act(PolicyInput {
                model,
                context: 0,
                goal,
                percept: &percept,
                steps: 0,
                weights: Some(&w),
            })
            .unwrap();
        let r = d.record.efe.clone().unwrap();
        (d, r)
    }

    #[test]
    fn one_step_moves_to_where_the_aliased_modes_look_different() {
        let model = Aliased { reveal_y: 0.6 };
        let mut p = policy(EfeConfig::default());
        // Two modes 0.25 apart see the same frame at y = 0.3.
        let (d, r) = decide(&mut p, &model, &[[0.2, 0.3], [0.45, 0.3]], None);
        assert_eq!(r.candidates.len(), 17);
        assert_eq!((r.horizon, r.modes, r.reach), (1, 2, None));
        let chosen = &r.candidates[r.chosen];
        // The first move that reveals the end, straight towards it.
        assert_eq!(chosen.move_m, vec![0.0, 0.5]);
        // It resolves the two equal modes: an information gain of ln 2.
        assert!((chosen.ambiguity + 2f64.ln()).abs() < 1e-9, "{chosen:?}");
        // Standing still (and moving along the texture) learns nothing (up
        // to the f32 rounding of the poses the model is given).
        assert!(
            r.candidates[0].ambiguity.abs() < 1e-6,
            "{:?}",
            r.candidates[0]
        );
        assert!(
            r.candidates[1].ambiguity.abs() < 1e-6,
            "{:?}",
            r.candidates[1]
        );
        for c in &r.candidates {
            assert_eq!(c.risk, 0.0);
            assert_eq!(c.g, c.risk + c.ambiguity);
            assert!(
                c.ambiguity <= 1e-12 && c.ambiguity >= -2f64.ln() - 1e-12,
                "{c:?}"
            );
            assert_eq!(c.plan_g, None);
        }
        match d.action {
            Some(crate::record::AgentAction::Delta { offset_m, .. }) => {
                assert_eq!(offset_m, [0.0, 0.5]);
            }
            a => panic!("expected a relative move, got {a:?}"),
        }
        assert_eq!(d.motion, [0.0, 0.5]);
    }

    /// A decoder whose error differs between the copies (a constant offset
    /// of one pixel, `bias` per period) predicts different frames for two
    /// modes that see the same one: that disagreement is there already
    /// and no move changes it, so standing still learns nothing and the
    /// move that reveals the end is found as without the error.
    #[test]
    fn a_disagreement_the_modes_already_have_tells_nothing() {
        struct Biased(Aliased);
        impl GenerativeModel for Biased {
            fn image_shape(&self) -> [usize; 3] {
                self.0.image_shape()
            }
            fn predict(&self, mu: &Tensor) -> aifnav_nn::error::Result<Tensor> {
                let rows = mu.to_dtype(DType::F64)?.to_vec2::<f64>()?;
                let data: Vec<f32> = rows
                    .iter()
                    .flat_map(|r| {
                        let mut v = self.0.image([r[0], r[1]]);
                        v[0] += 0.3 * (4.0 * r[0]).floor() as f32;
                        v
                    })
                    .collect();
                Ok(Tensor::from_vec(data, (rows.len(), 1, 1, 6), &Device::Cpu)?)
            }
            fn vjp(&self, a: &Tensor, b: &Tensor) -> aifnav_nn::error::Result<Tensor> {
                self.0.vjp(a, b)
            }
            fn jacobian(&self, a: &Tensor) -> aifnav_nn::error::Result<(Tensor, Tensor)> {
                self.0.jacobian(a)
            }
        }
        let model = Biased(Aliased { reveal_y: 0.6 });
        let modes = [[0.2, 0.3], [0.45, 0.3]];
        let mut p = policy(EfeConfig::default());
        let (_, r) = decide(&mut p, &model, &modes, None);
        assert!(
            r.candidates[0].ambiguity.abs() < 1e-6,
            "{:?}",
            r.candidates[0]
        );
        assert_eq!(r.candidates[r.chosen].move_m, vec![0.0, 0.5]);
        assert!((r.candidates[r.chosen].ambiguity + 2f64.ln()).abs() < 1e-6);
    }

    #[test]
    fn a_resolved_belief_without_a_goal_stays_and_with_one_seeks_it() {
        let model = Aliased { reveal_y: 0.6 };
        let mut p = policy(EfeConfig::default());
        let (_, r) = decide(&mut p, &model, &[[0.2, 0.3]], None);
        assert_eq!((r.chosen, r.modes), (0, 1));
        assert!(r.candidates.iter().all(|c| c.g == 0.0));
        // Hypotheses within merge_m join one mode.
        let (_, r) = decide(&mut p, &model, &[[0.2, 0.3], [0.22, 0.3]], None);
        assert_eq!((r.chosen, r.modes), (0, 1));
        // The goal's view is seen from (0.2, 0.8): the move there has no risk.
        let goal_image =
            Tensor::from_vec(model.image([0.2, 0.8]), (1, 1, 1, 6), &Device::Cpu).unwrap();
        let goal = Goal::new(&goal_image).unwrap();
        let (_, r) = decide(&mut p, &model, &[[0.2, 0.3]], Some(&goal));
        assert_eq!(r.candidates[r.chosen].move_m, vec![0.0, 0.5]);
        assert!(r.candidates[r.chosen].risk.abs() < 1e-9);
        assert!(r.candidates[0].risk > 1.0);
    }

    #[test]
    fn a_deeper_search_finds_the_end_one_step_cannot_reach() {
        let model = Aliased { reveal_y: 0.6 };
        let candidates = Some(vec![
            vec![0.0, 0.0],
            vec![0.0, 0.2],
            vec![0.0, -0.2],
            vec![0.2, 0.0],
        ]);
        let modes = [[0.2, 0.3], [0.45, 0.3]];
        // One step of 0.2 m reaches y = 0.5: every move ties, so without a
        // look along straight lines it stays.
        let mut one = policy(EfeConfig {
            candidates: candidates.clone(),
            reach: 1,
            ..EfeConfig::default()
        });
        let (_, r) = decide(&mut one, &model, &modes, None);
        assert_eq!((r.chosen, r.reach), (0, None), "{r:?}");
        assert!(r.candidates.iter().all(|c| c.g.abs() < 1e-6), "{r:?}");
        // Two repeats of the move towards the end reach y = 0.7.
        let mut line = policy(EfeConfig {
            candidates: candidates.clone(),
            ..EfeConfig::default()
        });
        let (d, r) = decide(&mut line, &model, &modes, None);
        assert_eq!((r.chosen, r.reach), (1, Some(2)), "{r:?}");
        assert_eq!(d.motion, [0.0, 0.2]);
        // Two steps reach y = 0.7, where the modes differ.
        let mut two = policy(EfeConfig {
            candidates,
            horizon: 2,
            beam: 3,
            ..EfeConfig::default()
        });
        let (d, r) = decide(&mut two, &model, &modes, None);
        assert_eq!(r.horizon, 2);
        assert_eq!(r.chosen, 1, "{r:?}");
        assert!(
            (r.candidates[1].plan_g.unwrap() + 2f64.ln()).abs() < 1e-6,
            "{r:?}"
        );
        // The beam of 3 expanded three of the four first moves, the one
        // towards the end among them; the fourth was pruned.
        assert_eq!(
            r.candidates.iter().filter(|c| c.plan_g.is_some()).count(),
            3
        );
        assert_eq!(d.motion, [0.0, 0.2]);
    }

    #[test]
    fn bad_settings_are_errors() {
        let err = |c: EfeConfig| c.validate().unwrap_err().to_string();
        assert!(
            err(EfeConfig {
                candidates: Some(vec![]),
                ..EfeConfig::default()
            })
            .contains("candidate set is empty")
        );
        assert!(
            err(EfeConfig {
                candidates: Some(vec![vec![0.0, 0.0], vec![f64::NAN, 0.1]]),
                ..EfeConfig::default()
            })
            .contains("candidate 1")
        );
        for horizon in [0, MAX_HORIZON + 1] {
            assert!(
                err(EfeConfig {
                    horizon,
                    ..EfeConfig::default()
                })
                .contains("outside the supported depths")
            );
        }
        assert!(
            err(EfeConfig {
                beam: 0,
                ..EfeConfig::default()
            })
            .contains("beam")
        );
        assert!(
            err(EfeConfig {
                reach: 0,
                ..EfeConfig::default()
            })
            .contains("reach must be in 1..=64")
        );
        assert!(
            err(EfeConfig {
                min_weight: 1.0,
                ..EfeConfig::default()
            })
            .contains("min_weight")
        );
        // A candidate of another dimension than the pose's.
        let three = EfeConfig {
            candidates: Some(vec![vec![0.0, 0.0, 0.1]]),
            ..EfeConfig::default()
        };
        let e = ExpectedFreeEnergy::<2>::new(delta_space(), three, GlobalConfig::default())
            .unwrap_err();
        assert!(e.to_string().contains("has 3 values"), "{e}");
        // Absolute targets are not moves.
        let abs = ActionSpace::new(
            &AgentConfig::global().with_action_mode(ActionMode::Absolute),
            UNIT,
        );
        let e = ExpectedFreeEnergy::<2>::new(abs, EfeConfig::default(), GlobalConfig::default())
            .unwrap_err();
        assert!(e.to_string().contains("action_mode = delta"), "{e}");
        // Without the global mode's weights there is nothing to weigh.
        let model = Aliased { reveal_y: 0.6 };
        let percept = percept(&[[0.2, 0.3]]);
        let e = policy(EfeConfig::default())
            .act(PolicyInput {
                model: &model,
                context: 0,
                goal: None,
                percept: &percept,
                steps: 0,
                weights: None,
            })
            .unwrap_err();
        assert!(e.to_string().contains("weighted hypotheses"), "{e}");
    }
}
