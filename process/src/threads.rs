//! How many threads each process of a run on one machine gets, so that together they do not
//! oversubscribe its cores (`foundobj train --cores N`).
//!
//! Every process left to itself starts libtorch's intra-op pool and a tokio runtime sized to
//! the whole machine; four such processes on two cores spend much of their time preempting
//! each other (OpenMP workers spin while they wait), and a distributed run measured about a
//! third of the single process's speed that way. The plan gives every process one compute
//! thread and one I/O thread, and the cores left over go where the run waits as actors grow:
//! half to the learner (its PPO update is the one serial step of an iteration), the rest
//! shared by the reward servers (their centre field scores every actor's candidates). Actors
//! keep one compute thread each: their policy forwards are small, and more actors, not more
//! threads per actor, is how rollouts scale.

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
        let learner_extra = spare.div_ceil(2);
        let reward_extra = (spare - learner_extra) / reward_servers;
        // An I/O thread more where many callers meet: the learner and the reward servers of
        // a run with more than a few actors, when there are cores for it.
        let busy_io = if actors > 4 && spare > 0 { 2 } else { 1 };
        ThreadPlan {
            cores,
            learner: ProcessThreads {
                compute: 1 + learner_extra,
                io: busy_io,
            },
            reward_server: ProcessThreads {
                compute: 1 + reward_extra,
                io: busy_io,
            },
            actor: ProcessThreads { compute: 1, io: 1 },
        }
    }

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
    fn two_cores_give_every_process_one_thread() {
        let p = ThreadPlan::new(2, 2, 1);
        assert_eq!(p.learner, ProcessThreads { compute: 1, io: 1 });
        assert_eq!(p.reward_server, ProcessThreads { compute: 1, io: 1 });
        assert_eq!(p.actor, ProcessThreads { compute: 1, io: 1 });
    }

    #[test]
    fn spare_cores_go_to_the_learner_then_the_reward_servers_and_never_past_the_machine() {
        let p = ThreadPlan::new(16, 4, 1);
        // 6 processes, 10 spare: 5 to the learner, 5 to the reward server.
        assert_eq!(p.learner.compute, 6);
        assert_eq!(p.reward_server.compute, 6);
        assert_eq!(p.actor.compute, 1);
        assert_eq!(total(&p, 4, 1), 16);
        for cores in 1..40 {
            for actors in 1..10 {
                for rewards in 1..4 {
                    let p = ThreadPlan::new(cores, actors, rewards);
                    let processes = 1 + actors + rewards;
                    assert!(total(&p, actors, rewards) <= cores.max(processes));
                    assert!(p.learner.compute >= p.reward_server.compute);
                }
            }
        }
    }

    #[test]
    fn zero_cores_count_as_one() {
        assert_eq!(ThreadPlan::new(0, 1, 1).cores, 1);
    }
}
