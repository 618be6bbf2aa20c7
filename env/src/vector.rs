//! N environments stepped in parallel (rayon) into contiguous batch buffers,
//! with Gymnasium's next-step autoreset.
//!
//! Autoreset (Gymnasium `AutoresetMode.NEXT_STEP`): when sub-env `i` ends
//! (terminated or truncated) at step `t`, its observation at `t` is the final
//! one; at step `t + 1` its action is ignored and it is reset instead
//! (continuing its own random stream), returning the first observation of
//! the new episode with reward 0 and both flags false.
//!
//! # Keeping the pool awake between steps
//! rayon's idle threads yield 33 times (a few microseconds when the core
//! is otherwise idle) and then sleep; waking a sleeping thread costs tens
//! of microseconds on a VM, about one env step. Whenever a pool thread
//! finished its share of a step early, it slept through the start of the
//! next one, and with 2 envs on 2 threads the calling thread then took
//! back the second env itself. So after a step, `VectorEnv` leaves one
//! *linger* job per other pool thread: it yields in a loop until the next
//! step starts or the linger time (default [`DEFAULT_LINGER`]) has passed,
//! so the thread is awake when the next step's work arrives. Yielding (not
//! spinning) keeps an oversubscribed core usable by others; the price is
//! at most the linger time of polling per pool thread after the last step.
//! Observations do not depend on it (each env's work is the same on any
//! thread).

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::time::{Duration, Instant};

use rayon::prelude::*;

use crate::env::{Env, EnvBuilder, Info, ResetOptions, Transition};
use crate::error::EnvError;

/// How long pool threads wait awake for the next step by default.
pub const DEFAULT_LINGER: Duration = Duration::from_micros(500);

/// A batch of identical envs with one contiguous buffer per output.
pub struct VectorEnv {
    envs: Vec<Env>,
    frame_len: usize,
    obs: Vec<u8>,
    goals: Option<Vec<u8>>,
    rewards: Vec<f64>,
    terminated: Vec<bool>,
    truncated: Vec<bool>,
    infos: Vec<Info>,
    autoreset: Vec<bool>,
    started: bool,
    /// Step counter the linger jobs watch (a new value ends them).
    generation: Arc<AtomicU64>,
    linger: Duration,
}

impl Drop for VectorEnv {
    fn drop(&mut self) {
        // Release the linger jobs at once.
        self.generation.fetch_add(1, Ordering::AcqRel);
    }
}

impl std::fmt::Debug for VectorEnv {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("VectorEnv")
            .field("num_envs", &self.envs.len())
            .finish()
    }
}

impl VectorEnv {
    /// `num_envs` envs built by `builder`.
    pub fn new(builder: &EnvBuilder, num_envs: usize) -> Result<VectorEnv, EnvError> {
        if num_envs == 0 {
            return Err(EnvError::Config("num_envs must be >= 1".into()));
        }
        let envs = (0..num_envs)
            .map(|_| builder.build())
            .collect::<Result<Vec<_>, _>>()?;
        let [h, w, c] = envs[0].frame_shape();
        let frame_len = h * w * c;
        let nav = builder.env_config().task == crate::env::Task::Navigation;
        let infos = envs.iter().map(Env::info).collect();
        Ok(VectorEnv {
            frame_len,
            obs: vec![0; num_envs * frame_len],
            goals: nav.then(|| vec![0; num_envs * frame_len]),
            rewards: vec![0.0; num_envs],
            terminated: vec![false; num_envs],
            truncated: vec![false; num_envs],
            autoreset: vec![false; num_envs],
            infos,
            envs,
            started: false,
            generation: Arc::new(AtomicU64::new(0)),
            linger: DEFAULT_LINGER,
        })
    }

    /// Sets how long the pool threads stay awake after a step, waiting for
    /// the next one (see the module docs); zero turns lingering off.
    pub fn set_linger(&mut self, linger: Duration) {
        self.linger = linger;
    }

    /// How long the pool threads stay awake after a step.
    pub fn linger(&self) -> Duration {
        self.linger
    }

    /// Ends the linger jobs of the previous step (its work is starting).
    fn next_generation(&self) -> u64 {
        self.generation.fetch_add(1, Ordering::AcqRel) + 1
    }

    /// Leaves one linger job per pool thread other than the caller, each
    /// yielding until generation `current` ends or the linger time passes.
    fn linger_after(&self, current: u64) {
        let threads = rayon::current_num_threads();
        if self.linger.is_zero() || self.envs.len() < 2 || threads < 2 {
            return;
        }
        // A caller inside the pool is one of its threads.
        let others = threads - usize::from(rayon::current_thread_index().is_some());
        for _ in 0..others {
            let generation = Arc::clone(&self.generation);
            let linger = self.linger;
            rayon::spawn(move || {
                let start = Instant::now();
                while generation.load(Ordering::Acquire) == current && start.elapsed() < linger {
                    std::thread::yield_now();
                }
            });
        }
    }

    /// Number of sub-envs.
    pub fn num_envs(&self) -> usize {
        self.envs.len()
    }

    /// The sub-envs (read-only).
    pub fn envs(&self) -> &[Env] {
        &self.envs
    }

    /// Number of components of one normalised action.
    pub fn action_dim(&self) -> usize {
        self.envs[0].action_dim()
    }

    /// `(height, width, 3)` of one frame.
    pub fn frame_shape(&self) -> [usize; 3] {
        self.envs[0].frame_shape()
    }

    /// Resets every sub-env; sub-env `i` gets seed `seed + i` (Gymnasium's
    /// convention), or continues its stream when `seed` is `None`.
    pub fn reset(&mut self, seed: Option<u64>) -> Result<(), EnvError> {
        let generation = self.next_generation();
        let n = self.envs.len();
        let frame_len = self.frame_len;
        let goals = self.goals.as_deref_mut();
        let peers = Peers::new(n, self.linger);
        let results: Vec<Result<Info, EnvError>> = self
            .envs
            .par_iter_mut()
            .zip(self.obs.par_chunks_mut(frame_len))
            .zip(goal_chunks(goals, frame_len, n))
            .enumerate()
            .map(|(i, ((env, obs), goal))| {
                peers.run(|| {
                    env.reset_in_place(
                        seed.map(|s| s.wrapping_add(i as u64)),
                        ResetOptions::default(),
                    )?;
                    copy_frames(env, obs, goal);
                    Ok(env.info())
                })
            })
            .collect();
        for (i, r) in results.into_iter().enumerate() {
            self.infos[i] = r?;
        }
        self.rewards.fill(0.0);
        self.terminated.fill(false);
        self.truncated.fill(false);
        self.autoreset.fill(false);
        self.started = true;
        self.linger_after(generation);
        Ok(())
    }

    /// Steps every sub-env with its row of `actions` (`num_envs x action_dim`
    /// normalised values, row-major). All actions are validated before any
    /// env moves, so a bad batch changes nothing.
    pub fn step(&mut self, actions: &[f64]) -> Result<(), EnvError> {
        if !self.started {
            return Err(EnvError::State("call reset before step".into()));
        }
        let n = self.envs.len();
        let dim = self.action_dim();
        if actions.len() != n * dim {
            return Err(EnvError::Action(format!(
                "expected {n} x {dim} = {} action values, got {}",
                n * dim,
                actions.len()
            )));
        }
        let parsed = self
            .envs
            .iter()
            .zip(actions.chunks_exact(dim))
            .enumerate()
            .map(|(i, (env, a))| {
                env.action_from_normalized(a).map_err(|e| match e {
                    // Name the sub-env once, without repeating "invalid action:".
                    EnvError::Action(msg) => EnvError::Action(format!("env {i}: {msg}")),
                    other => EnvError::Action(format!("env {i}: {other}")),
                })
            })
            .collect::<Result<Vec<_>, _>>()?;
        let generation = self.next_generation();
        let frame_len = self.frame_len;
        let goals = self.goals.as_deref_mut();
        let peers = Peers::new(n, self.linger);
        let results: Vec<Result<Transition, EnvError>> = self
            .envs
            .par_iter_mut()
            .zip(parsed.into_par_iter())
            .zip(self.autoreset.par_iter())
            .zip(self.obs.par_chunks_mut(frame_len))
            .zip(goal_chunks(goals, frame_len, n))
            .map(|((((env, action), &reset), obs), goal)| {
                peers.run(|| {
                    let t = if reset {
                        env.reset_in_place(None, ResetOptions::default())?;
                        Transition {
                            reward: 0.0,
                            terminated: false,
                            truncated: false,
                            info: env.info(),
                        }
                    } else {
                        env.step_in_place(action)?
                    };
                    copy_frames(env, obs, goal);
                    Ok(t)
                })
            })
            .collect();
        for (i, r) in results.into_iter().enumerate() {
            let t = r?;
            self.rewards[i] = t.reward;
            self.terminated[i] = t.terminated;
            self.truncated[i] = t.truncated;
            self.autoreset[i] = t.terminated || t.truncated;
            self.infos[i] = t.info;
        }
        self.linger_after(generation);
        Ok(())
    }

    /// All camera frames, `num_envs x H x W x 3` bytes.
    pub fn observations(&self) -> &[u8] {
        &self.obs
    }

    /// All goal frames (navigation), same layout.
    pub fn goal_observations(&self) -> Option<&[u8]> {
        self.goals.as_deref()
    }

    /// Rewards of the last step.
    pub fn rewards(&self) -> &[f64] {
        &self.rewards
    }

    /// Terminated flags of the last step.
    pub fn terminated(&self) -> &[bool] {
        &self.terminated
    }

    /// Truncated flags of the last step.
    pub fn truncated(&self) -> &[bool] {
        &self.truncated
    }

    /// Infos of the last step.
    pub fn infos(&self) -> &[Info] {
        &self.infos
    }
}

/// The envs of one step as they run: a thread that finishes its env once
/// every env has started (none is left in a queue for it to take) waits,
/// yielding, for the others still running, at most the linger time. So a
/// pool thread with the shorter share stays awake to the end of the step
/// instead of falling asleep and waking late for the next one.
struct Peers {
    n: usize,
    started: AtomicUsize,
    done: AtomicUsize,
    linger: Duration,
}

impl Peers {
    fn new(n: usize, linger: Duration) -> Peers {
        Peers {
            n,
            started: AtomicUsize::new(0),
            done: AtomicUsize::new(0),
            linger,
        }
    }

    /// Runs one env's work, then waits for its running peers (see above).
    fn run<T>(&self, work: impl FnOnce() -> T) -> T {
        self.started.fetch_add(1, Ordering::AcqRel);
        let out = work();
        self.done.fetch_add(1, Ordering::AcqRel);
        if !self.linger.is_zero() && self.started.load(Ordering::Acquire) == self.n {
            let start = Instant::now();
            while self.done.load(Ordering::Acquire) < self.n && start.elapsed() < self.linger {
                std::thread::yield_now();
            }
        }
        out
    }
}

/// Per-env goal slices, or `None` for every env when there are no goals.
fn goal_chunks(
    goals: Option<&mut [u8]>,
    frame_len: usize,
    n: usize,
) -> rayon::vec::IntoIter<Option<&mut [u8]>> {
    match goals {
        Some(g) => g.chunks_mut(frame_len).map(Some).collect::<Vec<_>>(),
        None => (0..n).map(|_| None).collect(),
    }
    .into_par_iter()
}

fn copy_frames(env: &Env, obs: &mut [u8], goal: Option<&mut [u8]>) {
    obs.copy_from_slice(env.frame().as_bytes());
    if let (Some(dst), Some(src)) = (goal, env.goal_frame()) {
        dst.copy_from_slice(src.as_bytes());
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::Task;
    use crate::world::World;

    fn builder() -> EnvBuilder {
        EnvBuilder::new(World::builtin("squares").unwrap())
            .task(Task::Navigation)
            .max_episode_steps(4)
    }

    #[test]
    fn equals_single_envs_stepped_in_turn_with_next_step_autoreset() {
        let n = 3;
        let mut venv = VectorEnv::new(&builder(), n).unwrap();
        let mut singles: Vec<Env> = (0..n).map(|_| builder().build().unwrap()).collect();
        venv.reset(Some(10)).unwrap();
        for (i, e) in singles.iter_mut().enumerate() {
            e.reset_in_place(Some(10 + i as u64), ResetOptions::default())
                .unwrap();
        }
        let mut pending = vec![false; n];
        for t in 0..10 {
            let actions: Vec<f64> = (0..n * 2)
                .map(|k| ((t * 7 + k) as f64 * 0.61).sin())
                .collect();
            venv.step(&actions).unwrap();
            for (i, e) in singles.iter_mut().enumerate() {
                let (r, term, trunc) = if pending[i] {
                    e.reset_in_place(None, ResetOptions::default()).unwrap();
                    (0.0, false, false)
                } else {
                    let a = e
                        .action_from_normalized(&actions[i * 2..i * 2 + 2])
                        .unwrap();
                    let s = e.step_in_place(a).unwrap();
                    (s.reward, s.terminated, s.truncated)
                };
                pending[i] = term || trunc;
                let fl = venv.frame_len;
                assert_eq!(
                    &venv.observations()[i * fl..(i + 1) * fl],
                    e.frame().as_bytes()
                );
                assert_eq!(venv.rewards()[i], r);
                assert_eq!((venv.terminated()[i], venv.truncated()[i]), (term, trunc));
                assert_eq!(venv.infos()[i], e.info());
            }
        }
    }

    /// Lingering (on, long, off) changes nothing observable: on a 2-thread
    /// pool, batches of 1-3 envs give the same frames and infos either way.
    #[test]
    fn lingering_does_not_change_observations() {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(2)
            .build()
            .unwrap();
        let run = |n: usize, linger: Duration| {
            pool.install(|| {
                let mut venv = VectorEnv::new(&builder(), n).unwrap();
                venv.set_linger(linger);
                assert_eq!(venv.linger(), linger);
                venv.reset(Some(3)).unwrap();
                let mut seen = Vec::new();
                for t in 0..6 {
                    let actions: Vec<f64> = (0..n * 2)
                        .map(|k| ((t * 5 + k) as f64 * 0.43).cos())
                        .collect();
                    venv.step(&actions).unwrap();
                    seen.push((venv.observations().to_vec(), venv.infos().to_vec()));
                }
                seen
            })
        };
        for n in 1..=3 {
            let off = run(n, Duration::ZERO);
            assert_eq!(run(n, DEFAULT_LINGER), off, "{n} envs");
            assert_eq!(run(n, Duration::from_millis(50)), off, "{n} envs");
        }
    }

    #[test]
    fn a_bad_action_batch_changes_nothing() {
        let mut venv = VectorEnv::new(&builder(), 2).unwrap();
        assert!(matches!(venv.step(&[0.0; 4]), Err(EnvError::State(_))));
        venv.reset(Some(0)).unwrap();
        let before = venv.infos().to_vec();
        let err = venv.step(&[0.0, 0.0, f64::NAN, 0.0]).unwrap_err();
        // The sub-env is named once and "invalid action" is not repeated.
        assert_eq!(
            err.to_string(),
            "invalid action: env 1: action[0] = NaN is not finite"
        );
        assert!(venv.step(&[0.0; 3]).is_err());
        assert_eq!(venv.infos(), &before[..]);
        venv.step(&[0.1; 4]).unwrap();
    }
}
