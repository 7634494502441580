//! Uniform experience replay with a fixed capacity (a ring buffer of f32 transitions).

use rand::Rng;

/// Transitions `(s, a, r, s', done)`; states are the actor's normalized inputs.
#[derive(Debug, Clone, PartialEq)]
pub struct ReplayBuffer {
    pub(crate) obs_dim: usize,
    pub(crate) capacity: usize,
    /// Next slot to write.
    pub(crate) head: usize,
    pub(crate) len: usize,
    pub(crate) obs: Vec<f32>,
    pub(crate) act: Vec<f32>,
    pub(crate) rew: Vec<f32>,
    pub(crate) next_obs: Vec<f32>,
    /// 1.0 when `s'` is terminal (no bootstrap); truncation is not terminal.
    pub(crate) done: Vec<f32>,
}

/// A sampled minibatch (preallocated, reused).
#[derive(Debug, Clone)]
pub struct Batch {
    pub rows: usize,
    pub obs: Vec<f32>,
    pub act: Vec<f32>,
    pub rew: Vec<f32>,
    pub next_obs: Vec<f32>,
    pub done: Vec<f32>,
}

impl Batch {
    pub fn new(rows: usize, obs_dim: usize) -> Self {
        Batch {
            rows,
            obs: vec![0.0; rows * obs_dim],
            act: vec![0.0; rows],
            rew: vec![0.0; rows],
            next_obs: vec![0.0; rows * obs_dim],
            done: vec![0.0; rows],
        }
    }
}

impl ReplayBuffer {
    /// An empty buffer. Memory grows as transitions arrive, up to `capacity`.
    pub fn new(obs_dim: usize, capacity: usize) -> Self {
        ReplayBuffer {
            obs_dim,
            capacity,
            head: 0,
            len: 0,
            obs: Vec::new(),
            act: Vec::new(),
            rew: Vec::new(),
            next_obs: Vec::new(),
            done: Vec::new(),
        }
    }

    pub fn len(&self) -> usize {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// Stores a transition, overwriting the oldest once full.
    pub fn push(&mut self, obs: &[f32], act: f32, rew: f32, next_obs: &[f32], done: bool) {
        let d = self.obs_dim;
        let done = if done { 1.0 } else { 0.0 };
        if self.len < self.capacity && self.head == self.len {
            self.obs.extend_from_slice(&obs[..d]);
            self.next_obs.extend_from_slice(&next_obs[..d]);
            self.act.push(act);
            self.rew.push(rew);
            self.done.push(done);
        } else {
            let i = self.head;
            self.obs[i * d..(i + 1) * d].copy_from_slice(&obs[..d]);
            self.next_obs[i * d..(i + 1) * d].copy_from_slice(&next_obs[..d]);
            self.act[i] = act;
            self.rew[i] = rew;
            self.done[i] = done;
        }
        self.head = (self.head + 1) % self.capacity;
        self.len = (self.len + 1).min(self.capacity);
    }

    /// Fills `batch` with `batch.rows` transitions drawn uniformly with replacement.
    /// Panics if the buffer is empty (a programming error).
    pub fn sample<R: Rng + ?Sized>(&self, rng: &mut R, batch: &mut Batch) {
        assert!(self.len > 0, "sampling an empty replay buffer");
        let d = self.obs_dim;
        for r in 0..batch.rows {
            let i = rng.random_range(0..self.len);
            batch.obs[r * d..(r + 1) * d].copy_from_slice(&self.obs[i * d..(i + 1) * d]);
            batch.next_obs[r * d..(r + 1) * d].copy_from_slice(&self.next_obs[i * d..(i + 1) * d]);
            batch.act[r] = self.act[i];
            batch.rew[r] = self.rew[i];
            batch.done[r] = self.done[i];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn ring_buffer_overwrites_the_oldest() {
        let mut b = ReplayBuffer::new(2, 3);
        for k in 0..5 {
            let x = k as f32;
            b.push(&[x, x], x, -x, &[x + 1.0, x + 1.0], k == 4);
        }
        assert_eq!(b.len(), 3);
        // Slots: 3, 4, 2.
        assert_eq!(b.act, vec![3.0, 4.0, 2.0]);
        assert_eq!(b.done, vec![0.0, 1.0, 0.0]);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
        let mut batch = Batch::new(50, 2);
        b.sample(&mut rng, &mut batch);
        for r in 0..50 {
            let a = batch.act[r];
            assert!([2.0, 3.0, 4.0].contains(&a));
            assert_eq!(batch.obs[2 * r], a);
            assert_eq!(batch.next_obs[2 * r + 1], a + 1.0);
            assert_eq!(batch.rew[r], -a);
        }
        assert!(batch.act.contains(&2.0) && batch.act.contains(&4.0));
    }
}
