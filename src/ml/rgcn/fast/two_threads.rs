//! One training on two cores: each thread runs one share's phases (see `mod.rs`), and they
//! meet twice an epoch, after the pair products and after the nodes.
//!
//! The threads do what [`FastRgcn::forward`], [`FastRgcn::backward`] and [`Adam::step`] do
//! in turn, each value computed by the same operations in the same order, so a training
//! gives the same bits on one thread or two (`tests/rgcn.rs` holds them to it).

use std::hint::spin_loop;
use std::ops::ControlFlow;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Condvar, Mutex, PoisonError};
use std::time::{Duration, Instant};

use super::adam::{Adam, Part};
use super::{
    CP_SHARE, Eval, FastRgcn, Handoff, Inputs, NodeBackward, NodeForward, PairBackward,
    PairForward, Share, add_node_sums, evaluate, read, write,
};
use crate::ml::rgcn::params::{Params, SLABS};

impl FastRgcn {
    /// `epochs` epochs of training from `params` with Adam at `lr`, the second share on a
    /// thread of its own; the trained weights are left in `params`. `on_epoch` sees each
    /// epoch (from 1) and may stop the training by returning `Break`, which this returns then.
    pub fn train_on_two_threads(
        &mut self,
        params: &mut Params,
        lr: f32,
        epochs: usize,
        on_epoch: &mut dyn FnMut(usize, Eval) -> ControlFlow<()>,
    ) -> ControlFlow<()> {
        let Self {
            inputs,
            shares: [first, second],
            handoff,
        } = self;
        let barrier = SpinBarrier::default();
        let stop = AtomicBool::new(false);
        // Each thread steps its own copy: its slabs, and the small arrays both keep alike.
        let mut second_params = params.clone();
        let flow = std::thread::scope(|scope| {
            scope.spawn(|| {
                let _guard = BreakOnPanic(&barrier);
                ShareEpochs {
                    share: second,
                    me: 1,
                    inputs,
                    handoff,
                    params: &mut second_params,
                    lr,
                    epochs,
                    barrier: &barrier,
                    stop: &stop,
                    on_epoch: None,
                }
                .run()
            });
            let _guard = BreakOnPanic(&barrier);
            ShareEpochs {
                share: first,
                me: 0,
                inputs,
                handoff,
                params,
                lr,
                epochs,
                barrier: &barrier,
                stop: &stop,
                on_epoch: Some(on_epoch),
            }
            .run()
        });
        let slab = params.w1.len() / SLABS;
        for &s in &second.slabs {
            let r = s * slab..(s + 1) * slab;
            params.w1[r.clone()].copy_from_slice(&second_params.w1[r]);
        }
        const { assert!(CP_SHARE == 1, "the second thread's share steps W_up") };
        params.w_up.copy_from_slice(&second_params.w_up);
        flow
    }
}

/// One thread's epochs: its share's phases, with the meetings between them.
struct ShareEpochs<'a> {
    share: &'a mut Share,
    me: usize,
    inputs: &'a Inputs,
    handoff: &'a [Handoff; 2],
    params: &'a mut Params,
    lr: f32,
    epochs: usize,
    barrier: &'a SpinBarrier,
    stop: &'a AtomicBool,
    /// The first thread's: it reports the epochs and decides when to stop.
    on_epoch: Option<&'a mut dyn FnMut(usize, Eval) -> ControlFlow<()>>,
}

impl ShareEpochs<'_> {
    fn run(mut self) -> ControlFlow<()> {
        let (share, me, inputs, handoff) = (self.share, self.me, self.inputs, self.handoff);
        let mut grads = self.params.zeros_like();
        let mut adam = Adam::new(self.params, self.lr);
        let slabs = share.slabs.clone();
        let part = Part::Share {
            slabs: &slabs,
            w_up: me == CP_SHARE,
        };
        let inv_n = 1.0 / inputs.n as f32;
        for epoch in 1..=self.epochs {
            share.run(PairForward {
                inputs,
                params: self.params,
                p: &mut write(&handoff[me].p),
            });
            self.barrier.wait();
            if self.stop.load(Ordering::Acquire) {
                return ControlFlow::Break(());
            }
            {
                let p = [read(&handoff[0].p), read(&handoff[1].p)];
                let mut sums = write(&handoff[me].sums);
                share.run(NodeForward {
                    params: self.params,
                    p: [&p[0], &p[1]],
                    sums: &mut sums,
                });
                let mut da1 = write(&handoff[me].da1);
                share.run(NodeBackward {
                    params: self.params,
                    inv_n,
                    da1: &mut da1,
                    sums: &mut sums,
                });
            }
            self.barrier.wait();
            let eval = {
                let da1 = [read(&handoff[0].da1), read(&handoff[1].da1)];
                share.run(PairBackward {
                    inputs,
                    params: self.params,
                    da1: [&da1[0], &da1[1]],
                    grads: &mut grads,
                });
                let sums = [read(&handoff[0].sums), read(&handoff[1].sums)];
                add_node_sums(&sums, &mut grads);
                evaluate(inputs.n, &sums)
            };
            adam.step_part(self.params, &grads, part);
            if let Some(on_epoch) = self.on_epoch.as_mut()
                && on_epoch(epoch, eval).is_break()
            {
                if epoch < self.epochs {
                    // The other thread is on its way to the next meeting: meet it there.
                    self.stop.store(true, Ordering::Release);
                    self.barrier.wait();
                }
                return ControlFlow::Break(());
            }
        }
        ControlFlow::Continue(())
    }
}

/// Two threads meeting. A waiting thread spins for up to [`SPIN`]: a phase takes tens of
/// microseconds, about what a sleeping thread takes to be woken. Then it sleeps until the
/// other arrives, so that a thread whose partner is not running gives its core up (yielding
/// instead made a training ten times slower with both cores busy elsewhere).
#[derive(Default)]
struct SpinBarrier {
    arrived: AtomicUsize,
    generation: AtomicUsize,
    broken: AtomicBool,
    sleepers: AtomicUsize,
    lock: Mutex<()>,
    woken: Condvar,
}

const SPIN: Duration = Duration::from_micros(50);

impl SpinBarrier {
    fn wait(&self) {
        let generation = self.generation.load(Ordering::SeqCst);
        if self.arrived.fetch_add(1, Ordering::AcqRel) == 1 {
            self.arrived.store(0, Ordering::Relaxed);
            self.generation
                .store(generation.wrapping_add(1), Ordering::SeqCst);
            // A sleeper counted itself before it last looked at the generation, so either it
            // saw the new one or it is counted here.
            if self.sleepers.load(Ordering::SeqCst) > 0 {
                let _lock = self.lock.lock().unwrap_or_else(PoisonError::into_inner);
                self.woken.notify_all();
            }
            return;
        }
        let start = Instant::now();
        let mut spins = 0u32;
        while self.generation.load(Ordering::Acquire) == generation {
            assert!(
                !self.broken.load(Ordering::SeqCst),
                "the other training thread panicked"
            );
            spins = spins.wrapping_add(1);
            if !spins.is_multiple_of(64) || start.elapsed() < SPIN {
                spin_loop();
                continue;
            }
            let mut lock = self.lock.lock().unwrap_or_else(PoisonError::into_inner);
            self.sleepers.fetch_add(1, Ordering::SeqCst);
            while self.generation.load(Ordering::SeqCst) == generation
                && !self.broken.load(Ordering::SeqCst)
            {
                lock = self
                    .woken
                    .wait(lock)
                    .unwrap_or_else(PoisonError::into_inner);
            }
            self.sleepers.fetch_sub(1, Ordering::SeqCst);
        }
    }
}

/// Breaks the barrier when its thread panics, so that the other stops waiting at it.
struct BreakOnPanic<'a>(&'a SpinBarrier);

impl Drop for BreakOnPanic<'_> {
    fn drop(&mut self) {
        if std::thread::panicking() {
            let barrier = self.0;
            barrier.broken.store(true, Ordering::SeqCst);
            let _lock = barrier.lock.lock().unwrap_or_else(PoisonError::into_inner);
            barrier.woken.notify_all();
        }
    }
}

#[cfg(test)]
mod tests {
    use std::panic::{AssertUnwindSafe, catch_unwind};

    use super::*;

    /// Between two meetings each thread adds one; after a meeting, both must see every add
    /// made before it and none made after it.
    #[test]
    fn the_barrier_keeps_two_threads_in_step() {
        let barrier = SpinBarrier::default();
        let count = AtomicUsize::new(0);
        let side = || {
            for round in 1..=10_000 {
                count.fetch_add(1, Ordering::Relaxed);
                barrier.wait();
                assert_eq!(
                    count.load(Ordering::Relaxed),
                    2 * round,
                    "after meeting {round}"
                );
                barrier.wait();
            }
        };
        std::thread::scope(|scope| {
            scope.spawn(side);
            side();
        });
    }

    #[test]
    fn a_panic_on_one_side_breaks_the_barrier_for_the_other() {
        let barrier = SpinBarrier::default();
        let waited = std::thread::scope(|scope| {
            let other = scope.spawn(|| {
                let _guard = BreakOnPanic(&barrier);
                panic!("the other thread's panic, on purpose");
            });
            let waited = catch_unwind(AssertUnwindSafe(|| barrier.wait()));
            assert!(other.join().is_err());
            waited
        });
        assert!(
            waited.is_err(),
            "the wait ended by a panic, not by a meeting"
        );
    }
}
