//! Survivor selection (`docs/model.md`, "Selection"): random pairwise tournaments remove dominated
//! members until `keep` remain; when the non-dominated set alone is larger than `keep`, a random
//! `keep` of it survive.

use rand::Rng;
use rand::seq::index::sample;

use crate::pareto::{Objectives, dominates, non_dominated};

/// Indices (ascending) of the `keep` survivors among `points`. All randomness comes from `rng`,
/// so the result is a pure function of the points and the stream.
pub fn select<R: Rng + ?Sized>(points: &[Objectives], keep: usize, rng: &mut R) -> Vec<usize> {
    let n = points.len();
    if n <= keep {
        return (0..n).collect();
    }
    let front = non_dominated(points);
    if front.len() >= keep {
        let mut chosen: Vec<usize> = sample(rng, front.len(), keep)
            .into_iter()
            .map(|k| front[k])
            .collect();
        chosen.sort_unstable();
        return chosen;
    }
    // A dominated member always has an undominated dominator left (dominance is transitive and
    // front members are never removed), so this loop ends.
    let mut alive: Vec<usize> = (0..n).collect();
    while alive.len() > keep {
        let i = rng.random_range(0..alive.len());
        let mut j = rng.random_range(0..alive.len() - 1);
        if j >= i {
            j += 1;
        }
        let (p, q) = (&points[alive[i]], &points[alive[j]]);
        if dominates(p, q) {
            alive.remove(j);
        } else if dominates(q, p) {
            alive.remove(i);
        }
    }
    alive
}

#[cfg(test)]
mod tests {
    use super::*;
    use sim_core::Seed;

    fn random_points(seed: u64, n: usize, coarse: bool) -> Vec<Objectives> {
        let mut rng = Seed::root(seed).label("points").rng();
        (0..n)
            .map(|i| {
                let (a, b): (f64, f64) = if coarse {
                    // Few distinct values: many exact ties.
                    (
                        f64::from(rng.random_range(0..4u8)),
                        f64::from(rng.random_range(0..4u8)),
                    )
                } else {
                    (rng.random_range(-5.0..5.0), rng.random_range(-1.0..1.0))
                };
                Objectives::new(i as u64, a, b)
            })
            .collect()
    }

    #[test]
    fn keeps_exactly_the_parent_count() {
        for seed in 0..300 {
            let n = 2 + (seed as usize % 50);
            let keep = 1 + (seed as usize % 25).min(n - 1);
            let pts = random_points(seed, n, seed % 3 == 0);
            let mut rng = Seed::root(seed).label("sel").rng();
            let kept = select(&pts, keep, &mut rng);
            assert_eq!(kept.len(), keep, "seed {seed}");
            assert!(kept.windows(2).all(|w| w[0] < w[1]));
        }
    }

    #[test]
    fn never_removes_a_front_member_while_a_dominated_one_remains() {
        for seed in 0..300 {
            let pts = random_points(seed, 51, seed % 2 == 0);
            let front = non_dominated(&pts);
            let mut rng = Seed::root(seed).label("sel").rng();
            let kept = select(&pts, 25, &mut rng);
            if front.len() <= 25 {
                for f in &front {
                    assert!(kept.contains(f), "seed {seed}: front member {f} removed");
                }
            } else {
                // Only front members survive when the front alone is too large.
                assert!(kept.iter().all(|k| front.contains(k)), "seed {seed}");
            }
            // Every removed member is dominated by someone.
            for i in (0..pts.len()).filter(|i| !kept.contains(i)) {
                if front.len() <= 25 {
                    assert!(pts.iter().any(|p| dominates(p, &pts[i])), "seed {seed}");
                }
            }
        }
    }

    #[test]
    fn large_front_keeps_a_random_subset_of_it() {
        // 30 mutually non-dominated points plus 10 dominated ones.
        let mut pts: Vec<Objectives> = (0..30)
            .map(|i| Objectives::new(i, f64::from(i as u32), -f64::from(i as u32)))
            .collect();
        pts.extend((30..40).map(|i| Objectives::new(i, -10.0, -100.0)));
        let a = select(&pts, 25, &mut Seed::root(1).rng());
        let b = select(&pts, 25, &mut Seed::root(2).rng());
        assert_eq!(a.len(), 25);
        assert!(a.iter().all(|&i| i < 30));
        assert_ne!(a, b, "different streams choose different subsets");
        assert_eq!(a, select(&pts, 25, &mut Seed::root(1).rng()));
    }

    #[test]
    fn exact_ties_keep_the_newer() {
        // Two identical members; the older must go, whatever the stream.
        for seed in 0..50 {
            let pts = [
                Objectives::new(3, 1.0, 1.0),
                Objectives::new(7, 1.0, 1.0),
                Objectives::new(5, 0.0, 2.0),
            ];
            let kept = select(&pts, 2, &mut Seed::root(seed).rng());
            assert_eq!(kept, vec![1, 2], "seed {seed}");
        }
    }

    #[test]
    fn no_removal_when_already_small() {
        let pts = random_points(4, 5, false);
        assert_eq!(
            select(&pts, 5, &mut Seed::root(0).rng()),
            vec![0, 1, 2, 3, 4]
        );
    }
}
