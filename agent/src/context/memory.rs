//! The context memory of thesis eqs. 8-9: every observation is labelled by
//! the classifier (`e_t = c(o_t)`, eq. 9) and the generative model in use is
//! the mode of the last `n` labels (`g_t = mode(e_{t-n+1..t})`, eq. 8).
//!
//! The window starts empty and holds the last `n` labels (the original code
//! kept the last 10 for `n = 10`, so "`[e_{t-n}, e_t]`" of eq. 8 is read as
//! `n` labels). Ties keep the older choice: if the active label is among the
//! most frequent it stays active; otherwise, among the tied labels, the one
//! whose oldest occurrence in the window is oldest wins. So a switch from
//! `A` to `B` needs `B` to strictly outnumber `A` in the window: 6 of the
//! last 10 with two classes and `n = 10` (docs/thesis.md, 'Context memory').

use std::collections::VecDeque;

use serde::{Deserialize, Serialize};

use crate::error::{AgentError, Result};

/// The mode of `window` (oldest label first) under the tie rule of the
/// module docs, given the currently active label. `None` for an empty
/// window.
pub fn windowed_mode(window: &[usize], active: Option<usize>) -> Option<usize> {
    let max_label = *window.iter().max()?;
    let mut counts = vec![0usize; max_label + 1];
    for &l in window {
        counts[l] += 1;
    }
    let top = *counts.iter().max()?;
    if let Some(a) = active.filter(|&a| counts.get(a) == Some(&top)) {
        return Some(a);
    }
    // Oldest first: the first label reaching the top count by occurrence order.
    window.iter().copied().find(|&l| counts[l] == top)
}

/// The rolling window of classifier labels and the active context.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ContextMemory {
    capacity: usize,
    num_classes: usize,
    window: VecDeque<usize>,
    counts: Vec<usize>,
    active: Option<usize>,
}

impl ContextMemory {
    /// An empty memory of `capacity` labels (`n` of eq. 8, >= 1) over
    /// `num_classes` classes (>= 1).
    pub fn new(capacity: usize, num_classes: usize) -> Result<Self> {
        if capacity == 0 || num_classes == 0 {
            return Err(AgentError::Invalid(format!(
                "context memory needs capacity >= 1 and classes >= 1, got {capacity} and {num_classes}"
            )));
        }
        Ok(Self {
            capacity,
            num_classes,
            window: VecDeque::with_capacity(capacity),
            counts: vec![0; num_classes],
            active: None,
        })
    }

    /// Adds the label of the newest observation (eq. 9), dropping the oldest
    /// when full, and returns the active context (eq. 8).
    pub fn push(&mut self, label: usize) -> Result<usize> {
        if label >= self.num_classes {
            return Err(AgentError::Invalid(format!(
                "label {label} out of range for {} classes",
                self.num_classes
            )));
        }
        if self.window.len() == self.capacity
            && let Some(old) = self.window.pop_front()
        {
            self.counts[old] -= 1;
        }
        self.window.push_back(label);
        self.counts[label] += 1;
        let top = self.counts.iter().copied().max().unwrap_or(0);
        let keep = self.active.is_some_and(|a| self.counts[a] == top);
        if !keep {
            self.active = self.window.iter().copied().find(|&l| self.counts[l] == top);
        }
        Ok(self.active.unwrap_or(label))
    }

    /// The active context, `None` before the first label.
    pub fn active(&self) -> Option<usize> {
        self.active
    }

    /// The labels in the window, oldest first.
    pub fn labels(&self) -> impl ExactSizeIterator<Item = usize> + '_ {
        self.window.iter().copied()
    }

    /// How often each class occurs in the window.
    pub fn counts(&self) -> &[usize] {
        &self.counts
    }

    /// Share of each class in the window (thesis fig. 14's memory ratio);
    /// all zero while empty.
    pub fn ratios(&self) -> Vec<f64> {
        let len = self.window.len().max(1) as f64;
        self.counts.iter().map(|&c| c as f64 / len).collect()
    }

    /// Labels currently held.
    pub fn len(&self) -> usize {
        self.window.len()
    }

    /// `true` before the first label.
    pub fn is_empty(&self) -> bool {
        self.window.is_empty()
    }

    /// The window length `n`.
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// Number of classes.
    pub fn num_classes(&self) -> usize {
        self.num_classes
    }

    /// Empties the window (the active context becomes `None`).
    pub fn clear(&mut self) {
        self.window.clear();
        self.counts.iter_mut().for_each(|c| *c = 0);
        self.active = None;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Runs `labels` through a memory, returning the active context after each.
    fn run(labels: &[usize], n: usize, classes: usize) -> Vec<usize> {
        let mut m = ContextMemory::new(n, classes).unwrap();
        labels.iter().map(|&l| m.push(l).unwrap()).collect()
    }

    /// Every label sequence of `len` over `classes` classes.
    fn all_sequences(len: usize, classes: usize) -> Vec<Vec<usize>> {
        let mut out = vec![vec![]];
        for _ in 0..len {
            out = out
                .into_iter()
                .flat_map(|s| {
                    (0..classes).map(move |c| {
                        let mut s = s.clone();
                        s.push(c);
                        s
                    })
                })
                .collect();
        }
        out
    }

    #[test]
    fn incremental_memory_matches_the_pure_rule_exhaustively() {
        for classes in 2..=3 {
            for n in 1..=4 {
                for seq in all_sequences(7, classes) {
                    let got = run(&seq, n, classes);
                    let mut active = None;
                    for (t, &g) in got.iter().enumerate() {
                        let window = &seq[(t + 1).saturating_sub(n)..=t];
                        active = windowed_mode(window, active);
                        assert_eq!(Some(g), active, "seq {seq:?} n {n} step {t}");
                    }
                }
            }
        }
    }

    #[test]
    fn active_is_always_a_most_frequent_label_and_switches_need_a_strict_majority() {
        for classes in 2..=3 {
            for n in 1..=5 {
                for seq in all_sequences(8, classes) {
                    let mut m = ContextMemory::new(n, classes).unwrap();
                    let mut prev: Option<usize> = None;
                    for &l in &seq {
                        let a = m.push(l).unwrap();
                        let top = *m.counts().iter().max().unwrap();
                        assert_eq!(m.counts()[a], top, "seq {seq:?} n {n}");
                        if let Some(p) = prev.filter(|&p| p != a) {
                            assert!(
                                m.counts()[a] > m.counts()[p],
                                "tie switched: seq {seq:?} n {n}"
                            );
                        }
                        prev = Some(a);
                    }
                }
            }
        }
    }

    #[test]
    fn first_label_sets_the_context_and_a_unanimous_window_wins() {
        assert_eq!(run(&[1], 10, 2), vec![1]);
        assert_eq!(run(&[2, 0, 0], 3, 3), vec![2, 2, 0]);
        // Window n = 3 full of 1s after steps 3..5.
        assert_eq!(run(&[0, 0, 0, 1, 1, 1], 3, 2), vec![0, 0, 0, 0, 1, 1]);
    }

    #[test]
    fn tie_keeps_the_active_label_not_the_first_occurring_one() {
        // After [0, 1, 1] the 1s lead; [1, 1, 0, 0] with n = 4 then ties 2-2:
        // the active 1 stays although 0 never left the window first.
        assert_eq!(run(&[0, 1, 1, 0], 4, 2), vec![0, 0, 1, 1]);
        // Tie between two inactive labels: the one seen first (oldest) wins.
        assert_eq!(windowed_mode(&[2, 1, 1, 2, 0], Some(0)), Some(2));
        assert_eq!(windowed_mode(&[], Some(0)), None);
    }

    #[test]
    fn switch_needs_six_of_the_last_ten() {
        // With two classes and n = 10, every switch happens exactly when the
        // new label holds 6 of the 10 (checked over all 2^14 sequences after
        // a full window of the old label).
        for tail in all_sequences(14, 2) {
            let mut seq = vec![0; 10];
            seq.extend(&tail);
            let mut m = ContextMemory::new(10, 2).unwrap();
            let mut prev = None;
            for &l in &seq {
                let a = m.push(l).unwrap();
                if let Some(p) = prev.filter(|&p| p != a) {
                    assert_eq!(m.counts()[a], 6, "switch {p}->{a} without 6 of 10: {seq:?}");
                }
                prev = Some(a);
            }
        }
    }

    #[test]
    fn fig14_scenario_switches_when_the_new_world_outnumbers_the_old() {
        // 30 steps; the camera turns to world 1 at step 14 (0-based): labels
        // 0 for steps 0..13, 1 from 14 on. The 1s hold 6 of the last 10 at
        // step 19, the first step at which they outnumber the 0s.
        let labels: Vec<usize> = (0..30).map(|t| usize::from(t >= 14)).collect();
        let mut m = ContextMemory::new(10, 2).unwrap();
        let mut switched_at = None;
        for (t, &l) in labels.iter().enumerate() {
            let a = m.push(l).unwrap();
            let r = m.ratios();
            assert!((r[0] + r[1] - 1.0).abs() < 1e-12);
            if t < 19 {
                assert_eq!(a, 0, "step {t}");
                assert!(r[1] <= 0.5, "step {t}");
            } else {
                assert_eq!(a, 1, "step {t}");
                assert!(r[1] > r[0], "step {t}");
            }
            if a == 1 && switched_at.is_none() {
                switched_at = Some(t);
            }
        }
        assert_eq!(switched_at, Some(19));
        assert_eq!(m.ratios(), vec![0.0, 1.0]);
    }

    #[test]
    fn invalid_inputs_are_errors() {
        assert!(ContextMemory::new(0, 2).is_err());
        assert!(ContextMemory::new(3, 0).is_err());
        let mut m = ContextMemory::new(3, 2).unwrap();
        assert!(m.push(2).is_err());
        assert!(m.is_empty() && m.active().is_none());
        m.push(1).unwrap();
        assert_eq!((m.len(), m.active()), (1, Some(1)));
        m.clear();
        assert!(m.is_empty() && m.active().is_none() && m.counts() == [0, 0]);
    }
}
