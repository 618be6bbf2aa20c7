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

use candle_core::{DType, Tensor};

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
        PoseSpace::<D>::clamp_position(PoseSpace::<D>::translate(mu, d), [0.0, 1.0])
    }

    /// Risk and ambiguity of each child of `nodes` (node-major, then
    /// candidate): one decoder call on every child's modes.
    fn score(
        &self,
        input: &PolicyInput<'_, D>,
        weights: &HypothesisWeights,
        w: &[f64],
        now: Option<&Tensor>,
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
        self.score_poses(input, weights, w, now, poses, goal_pose)
    }

    /// Risk and ambiguity of each child whose modes (in `w`'s order, `w.len()`
    /// per child) are at `poses`: one decoder call. `now`: the modes'
    /// predictions at their poses now, `(1, modes, pixels)` in f64 (`None`
    /// with one mode), which the ambiguity takes the children's relative to.
    fn score_poses(
        &self,
        input: &PolicyInput<'_, D>,
        weights: &HypothesisWeights,
        w: &[f64],
        now: Option<&Tensor>,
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
        let gram = match now {
            Some(now) if m > 1 => {
                // The modes' predictions now already disagree by the
                // decoder's own error (they all explain the frame just seen:
                // its information is in the weights): what a move can tell
                // apart is the change of their disagreement, so each child's
                // predictions are taken relative to the modes' predictions
                // now.
                let yc = y.reshape((children, m, y.dim(1)?))?.broadcast_sub(now)?;
                Some(yc.matmul(&yc.transpose(1, 2)?)?.to_vec3::<f64>()?)
            }
            _ => None,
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
        // The modes' predictions now, once per decision (see `score_poses`).
        let now = if modes.len() > 1 {
            Some(
                predict_images(input.model, &modes)?
                    .to_dtype(DType::F64)?
                    .flatten_from(1)?
                    .unsqueeze(0)?,
            )
        } else {
            None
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
            let scores = self.score(&input, weights, &w, now.as_ref(), &nodes, goal_pose)?;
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
                let scores =
                    self.score_poses(&input, weights, &w, now.as_ref(), poses, goal_pose)?;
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
mod tests;
