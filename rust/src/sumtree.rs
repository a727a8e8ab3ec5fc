//! Sum tree over non-negative priorities, with a parallel max tree.
//!
//! Leaves live at `base..base + capacity` of a heap-ordered array (`base` is
//! the next power of two, node 1 is the root). Every parent is recomputed as
//! `left + right` rather than adjusted by a delta, so the totals carry no drift
//! however many updates are applied. Hand-written because no maintained crate
//! offers batched range updates plus stratified search over f64 priorities.

use crate::error::{invalid, try_collect, try_vec, Error, Result};
use rand::Rng;
use rand_pcg::Pcg64;

#[derive(Debug, Clone)]
pub struct SumTree {
    capacity: usize,
    base: usize,
    sums: Vec<f64>,
    maxs: Vec<f64>,
}

impl SumTree {
    pub fn new(capacity: usize) -> Result<Self> {
        if capacity == 0 {
            return Err(invalid("SumTree capacity must be at least 1, got 0"));
        }
        let nodes = capacity
            .checked_next_power_of_two()
            .and_then(|b| b.checked_mul(2))
            .ok_or_else(|| invalid(format!("SumTree capacity {capacity} is too large")))?;
        let what = format!("SumTree of capacity {capacity}");
        Ok(Self {
            capacity,
            base: nodes / 2,
            sums: try_vec(nodes, 0.0, &what)?,
            maxs: try_vec(nodes, 0.0, &what)?,
        })
    }

    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// Sum of all priorities.
    pub fn total(&self) -> f64 {
        self.sums[1]
    }

    /// Largest priority (0 when every leaf is 0).
    pub fn max(&self) -> f64 {
        self.maxs[1]
    }

    /// The priorities of all leaves, in leaf order.
    pub fn leaves(&self) -> &[f64] {
        &self.sums[self.base..self.base + self.capacity]
    }

    pub fn get(&self, index: usize) -> Result<f64> {
        self.check_index(index)?;
        Ok(self.sums[self.base + index])
    }

    pub fn get_many(&self, indices: &[i64]) -> Result<Vec<f64>> {
        let leaves = self.checked_indices(indices)?;
        Ok(leaves.iter().map(|&i| self.sums[self.base + i]).collect())
    }

    /// Sets `priorities[j]` at `indices[j]`; with repeated indices the last wins.
    /// Everything is validated before anything is written. Ancestors shared
    /// by several leaves are recomputed once, level by level.
    pub fn update(&mut self, indices: &[i64], priorities: &[f64]) -> Result<()> {
        if indices.len() != priorities.len() {
            return Err(invalid(format!(
                "indices and priorities differ in length ({} vs {})",
                indices.len(),
                priorities.len()
            )));
        }
        check_priorities(priorities)?;
        let leaves = self.checked_indices(indices)?;
        let old: Vec<f64> = leaves.iter().map(|&l| self.sums[self.base + l]).collect();
        self.write_leaves(&leaves, priorities.iter().copied());
        if !self.total().is_finite() {
            // undo in reverse, so repeated indices get their first old value back
            self.write_leaves(&leaves.iter().rev().copied().collect::<Vec<_>>(), old.iter().rev().copied());
            return Err(overflow());
        }
        Ok(())
    }

    fn write_leaves(&mut self, leaves: &[usize], priorities: impl Iterator<Item = f64>) {
        let mut nodes: Vec<usize> = Vec::with_capacity(leaves.len());
        for (&leaf, p) in leaves.iter().zip(priorities) {
            let node = self.base + leaf;
            self.sums[node] = p;
            self.maxs[node] = p;
            nodes.push(node);
        }
        nodes.sort_unstable();
        while nodes.first().is_some_and(|&n| n > 1) {
            nodes.iter_mut().for_each(|n| *n /= 2);
            nodes.dedup();
            for &node in &nodes {
                self.pull(node);
            }
        }
    }

    /// Writes `priorities` to the contiguous leaves `start..start + len` and
    /// recomputes their ancestors level by level: O(len + log capacity).
    pub fn set_range(&mut self, start: usize, priorities: &[f64]) -> Result<()> {
        let end = start
            .checked_add(priorities.len())
            .filter(|&e| e <= self.capacity)
            .ok_or_else(|| {
                Error::IndexOutOfRange(format!(
                    "leaf range {start}..{}+{} exceeds capacity {}",
                    start,
                    priorities.len(),
                    self.capacity
                ))
            })?;
        check_priorities(priorities)?;
        if priorities.is_empty() {
            return Ok(());
        }
        let old = self.sums[self.base + start..self.base + end].to_vec();
        self.write_range(start, priorities);
        if !self.total().is_finite() {
            self.write_range(start, &old);
            return Err(overflow());
        }
        Ok(())
    }

    fn write_range(&mut self, start: usize, priorities: &[f64]) {
        let (mut lo, mut hi) = (self.base + start, self.base + start + priorities.len());
        self.sums[lo..hi].copy_from_slice(priorities);
        self.maxs[lo..hi].copy_from_slice(priorities);
        while lo > 1 {
            lo /= 2;
            hi = (hi - 1) / 2 + 1;
            for node in lo..hi {
                self.pull(node);
            }
        }
    }

    /// The leaf i with cumsum[i-1] <= u < cumsum[i], for 0 <= u < total.
    pub fn find(&self, u: f64) -> Result<usize> {
        let total = self.total();
        if !(u >= 0.0 && u < total) {
            return Err(Error::IndexOutOfRange(format!(
                "prefix sum {u} is outside [0, total = {total})"
            )));
        }
        Ok(self.descend(u))
    }

    pub fn find_many(&self, prefix_sums: &[f64]) -> Result<Vec<usize>> {
        crate::error::ensure_finite(prefix_sums, "prefix_sums")?;
        let total = self.total();
        if let Some(u) = prefix_sums.iter().find(|&&u| !(u >= 0.0 && u < total)) {
            return Err(Error::IndexOutOfRange(format!(
                "prefix sum {u} is outside [0, total = {total})"
            )));
        }
        self.descend_many(try_collect(prefix_sums.iter().copied(), "prefix sums")?)
    }

    /// Stratified proportional sampling: one uniform draw in each of
    /// `batch_size` equal segments of the total. Returns leaves and priorities.
    pub fn sample(&self, batch_size: usize, rng: &mut Pcg64) -> Result<(Vec<usize>, Vec<f64>)> {
        if batch_size == 0 {
            return Err(invalid("batch_size must be at least 1"));
        }
        let total = self.total();
        if total <= 0.0 {
            return Err(invalid("cannot sample: every priority is zero"));
        }
        let segment = total / batch_size as f64;
        let mut us = try_vec(batch_size, 0.0, "sample batch")?;
        for (j, u) in us.iter_mut().enumerate() {
            *u = (j as f64 + rng.random::<f64>()) * segment;
        }
        let leaves = self.descend_many(us)?;
        let priorities = try_collect(leaves.iter().map(|&i| self.sums[self.base + i]), "sample batch")?;
        Ok((leaves, priorities))
    }

    /// `descend` for many prefix sums at once, one tree level at a time: the
    /// walks are independent, so their cache misses overlap instead of
    /// queueing one behind another (about 30 % faster at capacity 1e6).
    fn descend_many(&self, mut us: Vec<f64>) -> Result<Vec<usize>> {
        let mut nodes = try_vec(us.len(), 1usize, "tree walks")?;
        let mut level_width = 1;
        while level_width < self.base {
            for (node, u) in nodes.iter_mut().zip(us.iter_mut()) {
                *node = self.step(*node, u);
            }
            level_width *= 2;
        }
        for node in nodes.iter_mut() {
            *node -= self.base;
        }
        Ok(nodes)
    }

    /// Walks from the root to a leaf. Rounding can leave `u` at or past the
    /// end of a subtree; the walk then never enters an empty subtree, so the
    /// leaf it returns always has a positive priority (given total > 0).
    fn descend(&self, mut u: f64) -> usize {
        let mut node = 1;
        while node < self.base {
            node = self.step(node, &mut u);
        }
        node - self.base
    }

    /// One level of a walk: into the left child if `u` falls inside it (or
    /// the right one is empty), else into the right child with `u` reduced.
    #[inline]
    fn step(&self, node: usize, u: &mut f64) -> usize {
        let left = 2 * node;
        let left_sum = self.sums[left];
        if *u < left_sum || self.sums[left + 1] <= 0.0 {
            left
        } else {
            *u -= left_sum;
            left + 1
        }
    }

    #[inline]
    fn pull(&mut self, node: usize) {
        let (l, r) = (2 * node, 2 * node + 1);
        self.sums[node] = self.sums[l] + self.sums[r];
        self.maxs[node] = self.maxs[l].max(self.maxs[r]);
    }

    fn check_index(&self, index: usize) -> Result<()> {
        if index >= self.capacity {
            return Err(Error::IndexOutOfRange(format!(
                "index {index} out of range for capacity {}",
                self.capacity
            )));
        }
        Ok(())
    }

    fn checked_indices(&self, indices: &[i64]) -> Result<Vec<usize>> {
        indices
            .iter()
            .map(|&i| {
                if i < 0 || i as u64 >= self.capacity as u64 {
                    Err(Error::IndexOutOfRange(format!(
                        "index {i} out of range for capacity {}",
                        self.capacity
                    )))
                } else {
                    Ok(i as usize)
                }
            })
            .collect()
    }
}

fn overflow() -> Error {
    Error::NonFinite("the sum of priorities would overflow float64; nothing was written".into())
}

fn check_priorities(priorities: &[f64]) -> Result<()> {
    crate::error::ensure_finite(priorities, "priorities")?;
    if let Some(p) = priorities.iter().find(|p| **p < 0.0) {
        return Err(invalid(format!("priorities must be non-negative, got {p}")));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use rand::SeedableRng;

    fn leaves_sum(t: &SumTree) -> f64 {
        t.leaves().iter().sum()
    }

    #[test]
    fn rejects_zero_capacity() {
        assert!(matches!(SumTree::new(0), Err(Error::InvalidArgument(_))));
    }

    #[test]
    fn rejects_bad_updates_without_writing() {
        let mut t = SumTree::new(4).unwrap();
        t.update(&[0], &[2.0]).unwrap();
        assert!(t.update(&[1, 4], &[1.0, 1.0]).is_err());
        assert!(t.update(&[1, -1], &[1.0, 1.0]).is_err());
        assert!(t.update(&[1, 2], &[1.0, f64::NAN]).is_err());
        assert!(t.update(&[1], &[-1.0]).is_err());
        assert!(t.update(&[1, 2], &[1.0]).is_err());
        assert_eq!(t.leaves(), &[2.0, 0.0, 0.0, 0.0]);
        assert_eq!(t.total(), 2.0);
    }

    #[test]
    fn find_rejects_out_of_range_prefix() {
        let mut t = SumTree::new(3).unwrap();
        assert!(t.find(0.0).is_err(), "empty tree has no leaf to find");
        t.update(&[0, 1, 2], &[1.0, 2.0, 3.0]).unwrap();
        assert!(t.find(6.0).is_err());
        assert!(t.find(-0.5).is_err());
        assert!(t.find(f64::NAN).is_err());
        assert_eq!(t.find(0.0).unwrap(), 0);
        assert_eq!(t.find(1.0).unwrap(), 1);
        assert_eq!(t.find(2.999).unwrap(), 1);
        assert_eq!(t.find(3.0).unwrap(), 2);
    }

    #[test]
    fn capacity_one_works() {
        let mut t = SumTree::new(1).unwrap();
        t.update(&[0], &[0.5]).unwrap();
        assert_eq!(t.find(0.25).unwrap(), 0);
        assert_eq!(t.max(), 0.5);
        let mut rng = Pcg64::seed_from_u64(0);
        assert_eq!(t.sample(3, &mut rng).unwrap().0, vec![0, 0, 0]);
    }

    #[test]
    fn sampling_skips_zero_leaves_even_at_the_top_edge() {
        let mut t = SumTree::new(8).unwrap();
        t.update(&[2, 5], &[1e-300, 1.0]).unwrap();
        let mut rng = Pcg64::seed_from_u64(7);
        let (leaves, _) = t.sample(1000, &mut rng).unwrap();
        assert!(leaves.iter().all(|&l| l == 2 || l == 5));
        // u just below the total must still land on the last positive leaf
        assert_eq!(t.descend(t.total() * (1.0 - 1e-16)), 5);
        assert_eq!(t.descend(t.total()), 5);
    }

    #[test]
    fn an_overflowing_total_is_refused_and_rolled_back() {
        let mut t = SumTree::new(5).unwrap();
        t.update(&[4], &[9.0]).unwrap();
        assert!(matches!(t.update(&[0, 1, 0], &[1.0, 1.7e308, 1.7e308]), Err(Error::NonFinite(_))));
        assert_eq!(t.leaves(), &[0.0, 0.0, 0.0, 0.0, 9.0]);
        assert_eq!((t.total(), t.max()), (9.0, 9.0));
        assert!(t.set_range(0, &[1.7e308, 1.7e308]).is_err());
        assert_eq!(t.leaves(), &[0.0, 0.0, 0.0, 0.0, 9.0]);
    }

    proptest! {
        #[test]
        fn batched_updates_with_repeats_match_sequential_ones(
            capacity in 1usize..200,
            batches in prop::collection::vec(prop::collection::vec((0usize..200, 0u32..100), 1..40), 1..10),
        ) {
            let mut batched = SumTree::new(capacity).unwrap();
            let mut reference = vec![0.0f64; capacity];
            for batch in batches {
                let idx: Vec<i64> = batch.iter().map(|(i, _)| (i % capacity) as i64).collect();
                let p: Vec<f64> = batch.iter().map(|(_, v)| *v as f64).collect();
                batched.update(&idx, &p).unwrap();
                for (&i, &v) in idx.iter().zip(&p) {
                    reference[i as usize] = v; // last repeat wins
                }
                prop_assert_eq!(batched.leaves(), &reference[..]);
                prop_assert_eq!(batched.total(), reference.iter().sum::<f64>());
                prop_assert_eq!(batched.max(), reference.iter().cloned().fold(0.0, f64::max));
            }
        }

        // Integer-valued priorities keep every partial sum exact, so the
        // invariants can be checked with equality.
        #[test]
        fn total_and_max_match_leaves_after_any_updates(
            capacity in 1usize..300,
            ops in prop::collection::vec((0usize..300, 0u32..1000, any::<bool>()), 1..200),
        ) {
            let mut t = SumTree::new(capacity).unwrap();
            let mut reference = vec![0.0f64; capacity];
            for (i, p, as_range) in ops {
                let i = i % capacity;
                if as_range {
                    let len = (capacity - i).min(3);
                    let vals: Vec<f64> = (0..len).map(|k| (p + k as u32) as f64).collect();
                    t.set_range(i, &vals).unwrap();
                    reference[i..i + len].copy_from_slice(&vals);
                } else {
                    t.update(&[i as i64], &[p as f64]).unwrap();
                    reference[i] = p as f64;
                }
                prop_assert_eq!(t.total(), reference.iter().sum::<f64>());
                prop_assert_eq!(t.total(), leaves_sum(&t));
                prop_assert_eq!(t.max(), reference.iter().cloned().fold(0.0, f64::max));
                prop_assert_eq!(t.leaves(), &reference[..]);
            }
        }

        #[test]
        fn find_is_consistent_with_prefix_sums(
            priorities in prop::collection::vec(0u32..50, 1..200),
            fractions in prop::collection::vec(0.0f64..1.0, 1..50),
        ) {
            let mut t = SumTree::new(priorities.len()).unwrap();
            let idx: Vec<i64> = (0..priorities.len() as i64).collect();
            let p: Vec<f64> = priorities.iter().map(|&v| v as f64).collect();
            t.update(&idx, &p).unwrap();
            prop_assume!(t.total() > 0.0);
            let cumsum: Vec<f64> = p.iter().scan(0.0, |s, v| { *s += v; Some(*s) }).collect();
            for f in fractions {
                // also probe exact segment boundaries, where off-by-one bugs live
                let u = (f * t.total()).floor();
                for u in [f * t.total(), u] {
                    let i = t.find(u).unwrap();
                    let lo = if i == 0 { 0.0 } else { cumsum[i - 1] };
                    prop_assert!(lo <= u && u < cumsum[i], "u={} leaf={} lo={} hi={}", u, i, lo, cumsum[i]);
                }
            }
        }

        #[test]
        fn float_priorities_find_within_rounding(
            priorities in prop::collection::vec(0.0f64..1e3, 1..200),
            fractions in prop::collection::vec(0.0f64..1.0, 1..50),
        ) {
            let mut t = SumTree::new(priorities.len()).unwrap();
            let idx: Vec<i64> = (0..priorities.len() as i64).collect();
            t.update(&idx, &priorities).unwrap();
            prop_assume!(t.total() > 0.0);
            let cumsum: Vec<f64> = priorities.iter().scan(0.0, |s, v| { *s += v; Some(*s) }).collect();
            let tol = 1e-9 * t.total();
            for f in fractions {
                let u = f * t.total();
                let i = t.find(u).unwrap();
                prop_assert!(priorities[i] > 0.0);
                let lo = if i == 0 { 0.0 } else { cumsum[i - 1] };
                prop_assert!(lo - tol <= u && u < cumsum[i] + tol);
            }
        }
    }
}
