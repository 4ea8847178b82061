//! The experiment: each trial's state machine and its evolution, the driver that runs the
//! trials, their checkpoints and rollbacks, and the run directory's lock.

pub mod checkpoint;
pub mod evaluator;
pub mod evolution;
pub mod front_check;
pub mod observer;
pub mod rollback;
pub mod run;
pub mod run_lock;
pub mod settings;
pub mod trial;
