//! The named random streams of one trial: every random choice of the trial derives from
//! `Seed::root(run seed).label(method).index(trial)` and a purpose, never from a shared generator.

use sim_core::Seed;

use crate::method::Method;

/// The stream tree of one trial of one method.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Streams {
    root: Seed,
}

impl Streams {
    /// The streams of trial `trial` of `method` in the run seeded `run_seed`.
    pub fn new(run_seed: u64, method: Method, trial: u32) -> Self {
        Streams {
            root: Seed::root(run_seed)
                .label(method.name())
                .index(u64::from(trial)),
        }
    }

    /// The trial's root stream (recorded in the manifest).
    pub fn root(&self) -> Seed {
        self.root
    }

    /// The random genome of a new individual (initial population, AFPO newcomers).
    pub fn genome(&self, robot: u64) -> Seed {
        self.root.label("genome").index(robot)
    }

    /// The mutation that makes child `robot` from its parent.
    pub fn mutation(&self, robot: u64) -> Seed {
        self.root.label("mutation").index(robot)
    }

    /// Survivor selection after generation `generation`.
    pub fn selection(&self, generation: u32) -> Seed {
        self.root.label("selection").index(u64::from(generation))
    }

    /// The evaluation of robot `robot` (the regression's random stream).
    pub fn evaluation(&self, robot: u64) -> Seed {
        self.root.label("evaluation").index(robot)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn streams_differ_by_method_trial_and_purpose() {
        let a = Streams::new(0, Method::Precog, 0);
        let b = Streams::new(0, Method::Afpo, 0);
        let c = Streams::new(0, Method::Precog, 1);
        assert_ne!(a.genome(0), b.genome(0));
        assert_ne!(a.genome(0), c.genome(0));
        assert_ne!(a.genome(3), a.mutation(3));
        assert_ne!(a.evaluation(3), a.mutation(3));
        assert_eq!(
            a.selection(2),
            Streams::new(0, Method::Precog, 0).selection(2)
        );
    }
}
