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
use crate::ml::rgcn::params::Params;

impl FastRgcn {
    /// `epochs` epochs of training from `params` with `adam`, the second share on a thread of
    /// its own; the trained weights and the optimiser's state are left in `params` and
    /// `adam`. `on_epoch` sees each epoch (from 1) and may stop the training by returning
    /// `Break`. When the meetings keep waiting for a thread that is not running (the machine
    /// is busy elsewhere), the training hands back early, to go on on one thread: see
    /// [`Ended::After`].
    pub fn train_on_two_threads(
        &mut self,
        params: &mut Params,
        adam: &mut Adam,
        epochs: usize,
        on_epoch: &mut dyn FnMut(usize, Eval) -> ControlFlow<()>,
    ) -> Ended {
        let Self {
            inputs,
            shares: [first, second],
            handoff,
        } = self;
        let barrier = SpinBarrier::default();
        let stop = AtomicBool::new(false);
        // Each thread steps its own copy: its slabs, and the small arrays both keep alike.
        let mut second_params = params.clone();
        let mut second_adam = adam.clone();
        let ended = std::thread::scope(|scope| {
            scope.spawn(|| {
                let _guard = BreakOnPanic(&barrier);
                ShareEpochs {
                    share: second,
                    me: 1,
                    inputs,
                    handoff,
                    params: &mut second_params,
                    adam: &mut second_adam,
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
                adam,
                epochs,
                barrier: &barrier,
                stop: &stop,
                on_epoch: Some(on_epoch),
            }
            .run()
        });
        const { assert!(CP_SHARE == 1, "the second thread's share steps W_up") };
        params.take_slabs_and_w_up(&second_params, &second.slabs);
        adam.take_part(&second_adam, &second.slabs);
        ended
    }
}

/// How a training on two threads ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ended {
    /// `on_epoch` stopped it.
    Stopped,
    /// After this many epochs: all of them, or fewer when the second thread kept being waited
    /// for (the rest is the caller's to run on one thread; the result is the same).
    After(usize),
}

/// Epochs in a window of meetings: the sleeps are counted from its start.
const ALONE_WINDOW: usize = 100;
/// Sleeps in one window (of its 200 meetings) at which the training goes on alone. On a
/// quiet machine a meeting rarely waits the [`SPIN`] it takes to sleep.
const ALONE_AFTER_SLEEPS: usize = 20;

/// One thread's epochs: its share's phases, with the meetings between them.
struct ShareEpochs<'a> {
    share: &'a mut Share,
    me: usize,
    inputs: &'a Inputs,
    handoff: &'a [Handoff; 2],
    params: &'a mut Params,
    adam: &'a mut Adam,
    epochs: usize,
    barrier: &'a SpinBarrier,
    stop: &'a AtomicBool,
    /// The first thread's: it reports the epochs and decides when to stop.
    on_epoch: Option<&'a mut dyn FnMut(usize, Eval) -> ControlFlow<()>>,
}

impl ShareEpochs<'_> {
    fn run(mut self) -> Ended {
        let (share, me, inputs, handoff) = (self.share, self.me, self.inputs, self.handoff);
        let mut grads = self.params.zeros_like();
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
                return Ended::Stopped;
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
            self.adam.step_part(self.params, &grads, part);
            let Some(on_epoch) = self.on_epoch.as_mut() else {
                continue;
            };
            let ended = if on_epoch(epoch, eval).is_break() {
                Ended::Stopped
            } else if self.barrier.window_sleeps() >= ALONE_AFTER_SLEEPS {
                // At once, not at the window's end: on a machine busy elsewhere nearly every
                // meeting sleeps, each after a whole spin.
                Ended::After(epoch)
            } else {
                if epoch % ALONE_WINDOW == 0 {
                    self.barrier.start_window();
                }
                continue;
            };
            if epoch < self.epochs {
                // The other thread is on its way to the next meeting: meet it there.
                self.stop.store(true, Ordering::Release);
                self.barrier.wait();
            }
            return ended;
        }
        Ended::After(self.epochs)
    }
}

/// Two threads meeting. A waiting thread spins for up to [`SPIN`], then sleeps until the other
/// arrives, so that a thread whose partner is not running gives its core up (yielding instead
/// made a training ten times slower with both cores busy elsewhere). The spin outlasts what
/// usually takes a thread's core for a moment: in the service, a request's handling or the
/// kernel's own work, which preempt the training's idle priority. With 50 µs, a training
/// there went on alone within 100 epochs in most runs (README, "One training on two cores").
#[derive(Default)]
struct SpinBarrier {
    arrived: AtomicUsize,
    generation: AtomicUsize,
    broken: AtomicBool,
    sleepers: AtomicUsize,
    /// Waits that slept since the first thread began the window ([`Self::start_window`]).
    window_sleeps: AtomicUsize,
    lock: Mutex<()>,
    woken: Condvar,
}

const SPIN: Duration = Duration::from_micros(500);

impl SpinBarrier {
    /// The waits that slept since [`Self::start_window`].
    fn window_sleeps(&self) -> usize {
        self.window_sleeps.load(Ordering::Relaxed)
    }

    fn start_window(&self) {
        self.window_sleeps.store(0, Ordering::Relaxed);
    }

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
            self.window_sleeps.fetch_add(1, Ordering::Relaxed);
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
