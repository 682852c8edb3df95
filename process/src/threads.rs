//! How many threads each process of a run on one machine gets, so that together they do not
//! oversubscribe its cores (`foundobj train --cores N`).
//!
//! Every process left to itself starts libtorch's intra-op pool and a tokio runtime sized to
//! the whole machine; four such processes on two cores spend much of their time preempting
//! each other (OpenMP workers spin while they wait), and a distributed run measured about a
//! third of the single process's speed that way. The plan gives every other process one
//! compute thread and one I/O thread, and the cores left over to the reward servers (their
//! centre field scores every actor's candidates); actors keep one compute thread each: their
//! policy forwards are small, and more actors, not more threads per actor, is how rollouts
//! scale. The learner runs libtorch on every core, as the single process does: libtorch's
//! reductions depend on the thread count, and with the same count a run reproduces the single
//! process's losses bit for bit. Its pool sleeps between the updates instead of spinning
//! (`OMP_WAIT_POLICY=PASSIVE`, [`ThreadPlan::WAIT_POLICY`], set for every process of the
//! run), so the cores it does not use are the others'.

/// The threads of one process.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ProcessThreads {
    /// libtorch intra-op threads.
    pub compute: usize,
    /// tokio worker threads.
    pub io: usize,
}

/// The threads of every process of a run on one machine.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ThreadPlan {
    /// The cores the plan is for.
    pub cores: usize,
    /// The learner.
    pub learner: ProcessThreads,
    /// Each reward server.
    pub reward_server: ProcessThreads,
    /// Each actor.
    pub actor: ProcessThreads,
}

impl ThreadPlan {
    /// The plan for `actors` actors and `reward_servers` reward servers beside one learner
    /// on `cores` cores (0 counts as 1).
    pub fn new(cores: usize, actors: usize, reward_servers: usize) -> Self {
        let cores = cores.max(1);
        let reward_servers = reward_servers.max(1);
        let processes = 1 + reward_servers + actors;
        let spare = cores.saturating_sub(processes);
        let reward_extra = spare / 2 / reward_servers;
        // An I/O thread more where many callers meet: the learner and the reward servers of
        // a run with more than a few actors, when there are cores for it.
        let busy_io = if actors > 4 && spare > 0 { 2 } else { 1 };
        ThreadPlan {
            cores,
            learner: ProcessThreads {
                compute: cores,
                io: busy_io,
            },
            reward_server: ProcessThreads {
                compute: 1 + reward_extra,
                io: busy_io,
            },
            actor: ProcessThreads { compute: 1, io: 1 },
        }
    }

    /// The OpenMP wait policy every process of a planned run gets (unless the environment
    /// sets one): idle libtorch workers sleep instead of spinning on cores other processes
    /// need.
    pub const WAIT_POLICY: (&'static str, &'static str) = ("OMP_WAIT_POLICY", "PASSIVE");

    /// The cores of this machine (those this process may run on).
    pub fn available_cores() -> usize {
        std::thread::available_parallelism().map_or(1, |n| n.get())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The compute threads of every process together.
    fn total(p: &ThreadPlan, actors: usize, rewards: usize) -> usize {
        p.learner.compute + rewards * p.reward_server.compute + actors * p.actor.compute
    }

    #[test]
    fn two_cores_give_the_learner_both_and_every_other_process_one_thread() {
        let p = ThreadPlan::new(2, 2, 1);
        assert_eq!(p.learner, ProcessThreads { compute: 2, io: 1 });
        assert_eq!(p.reward_server, ProcessThreads { compute: 1, io: 1 });
        assert_eq!(p.actor, ProcessThreads { compute: 1, io: 1 });
    }

    #[test]
    fn the_learner_gets_every_core_the_others_never_more_than_the_machine() {
        let p = ThreadPlan::new(16, 4, 1);
        // 6 processes, 10 spare: half of them to the reward server.
        assert_eq!(p.learner.compute, 16);
        assert_eq!(p.reward_server.compute, 6);
        assert_eq!(p.actor.compute, 1);
        for cores in 1..40 {
            for actors in 1..10 {
                for rewards in 1..4 {
                    let p = ThreadPlan::new(cores, actors, rewards);
                    let processes = 1 + actors + rewards;
                    assert_eq!(p.learner.compute, cores);
                    assert!(total(&p, actors, rewards) - p.learner.compute <= cores.max(processes));
                }
            }
        }
    }

    #[test]
    fn zero_cores_count_as_one() {
        assert_eq!(ThreadPlan::new(0, 1, 1).cores, 1);
    }
}
