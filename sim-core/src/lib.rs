//! Pure, synchronous, deterministic evaluation of a PRECOG genome.
//!
//! `sim-core` never reads a file, never spawns a thread, and reads a clock only to time itself and
//! for the regression safety timeout: the same genome, config and
//! seed give the same bytes out in any process on any machine.

pub mod controller;
pub mod episode;
pub mod evaluate;
pub mod fitness;
pub mod float;
pub mod genome;
pub mod pose;
pub mod regression;
pub mod robot;
pub mod seed;

pub use controller::{Controller, Senses};
pub use episode::{EpisodeConfig, EpisodeError, JointModel, Trajectory};
pub use evaluate::{Evaluation, EvaluationConfig, EvaluationError, evaluate};
pub use genome::{Genome, GenomeError, Preset};
pub use robot::Robot;
pub use seed::Seed;

/// The fastest the torso moves over the ground (its horizontal speed, m/s, from one step to the
/// next), with a margin: `tests/physics.rs` (`random_genomes_stay_sane`) checks it holds at every
/// step of random genomes. Measured (see docs/distributed.md, "Security"): 4.55 m/s at the worst
/// step of the 118 committed paper-run and sample-run trajectories (a fall), 2.59 m over their
/// fastest second, 0.64 m/s over a whole episode; 3.61 m/s at the worst step of the first 24
/// random genomes of that test. An efficacy is the torso's x at the end, so it
/// is at most this times the episode's duration, plus the start's offset; the wire refuses more.
pub const TORSO_TOP_SPEED: f64 = 6.0;

/// The physics an episode runs on: the rapier3d release and the patch series of
/// `vendor/patches/rapier3d` it is built with (`docs/physics.md`, "The patched Rapier"). A run
/// records it in its manifest (`provenance.build.physics`), and a report says so when it replays
/// a run's robots on other physics than the run's.
pub const PHYSICS: &str = "rapier3d 0.36.1 + patches 0001-0010";

#[cfg(test)]
mod tests {
    use super::PHYSICS;

    #[test]
    fn physics_names_the_whole_patch_series() {
        let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../vendor/patches/rapier3d");
        let patches = std::fs::read_dir(dir)
            .expect("vendor/patches/rapier3d")
            .filter_map(|e| e.ok())
            .filter(|e| e.file_name().to_string_lossy().ends_with(".patch"))
            .count();
        assert!(patches > 0);
        assert!(
            PHYSICS.ends_with(&format!("0001-{patches:04}")),
            "PHYSICS = {PHYSICS:?} but vendor/patches/rapier3d holds {patches} patches"
        );
    }
}
