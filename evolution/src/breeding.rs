//! Making the next generation's newborns: one mutated child per parent (one weight redrawn), and
//! for AFPO one random newcomer of age 0. Children inherit their parent's age.

use sim_core::{Genome, Preset};

use crate::streams::Streams;

/// A parent as breeding sees it.
#[derive(Debug, Clone, Copy)]
pub struct Parent<'a> {
    /// Its id.
    pub id: u64,
    /// Its age now (the child inherits it).
    pub age: u32,
    /// Its controller.
    pub genome: &'a Genome,
}

/// A robot born this generation, not yet evaluated.
#[derive(Debug, Clone, PartialEq)]
pub struct Newborn {
    /// Its id (consecutive from the trial's next free id).
    pub id: u64,
    /// The parent it was mutated from; `None` for a random individual.
    pub parent_id: Option<u64>,
    /// Its age at birth.
    pub age: u32,
    /// Its controller.
    pub genome: Genome,
}

/// A random individual of age 0 (initial population and AFPO newcomers).
pub fn random_individual(id: u64, preset: Preset, streams: &Streams) -> Newborn {
    Newborn {
        id,
        parent_id: None,
        age: 0,
        genome: Genome::from_seed(preset, streams.genome(id)),
    }
}

/// The newborns of one generation: children of `parents` in the given order (ids `next_id`,
/// `next_id + 1`, ...), then `newcomers` random individuals.
pub fn breed(
    parents: &[Parent<'_>],
    newcomers: u32,
    next_id: u64,
    streams: &Streams,
) -> Vec<Newborn> {
    let mut born: Vec<Newborn> = parents
        .iter()
        .zip(next_id..)
        .map(|(p, id)| {
            let (genome, _) = p.genome.mutate(&mut streams.mutation(id).rng());
            Newborn {
                id,
                parent_id: Some(p.id),
                age: p.age,
                genome,
            }
        })
        .collect();
    let preset = parents
        .first()
        .map_or(Preset::default(), |p| p.genome.preset());
    let first = next_id + parents.len() as u64;
    for id in first..first + u64::from(newcomers) {
        born.push(random_individual(id, preset, streams));
    }
    born
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::method::Method;

    fn differing(a: &Genome, b: &Genome) -> usize {
        a.flat()
            .iter()
            .zip(b.flat())
            .filter(|(x, y)| **x != *y)
            .count()
    }

    #[test]
    fn children_differ_in_at_most_one_weight_and_inherit_age() {
        let s = Streams::new(0, Method::Precog, 0);
        let parents: Vec<Genome> = (0..25)
            .map(|i| random_individual(i, Preset::Paper, &s).genome)
            .collect();
        let view: Vec<Parent<'_>> = parents
            .iter()
            .enumerate()
            .map(|(i, g)| Parent {
                id: i as u64,
                age: i as u32 % 4,
                genome: g,
            })
            .collect();
        let born = breed(&view, 0, 25, &s);
        assert_eq!(born.len(), 25);
        let mut changed_once = 0;
        for (b, p) in born.iter().zip(&view) {
            assert_eq!(b.parent_id, Some(p.id));
            assert_eq!(b.age, p.age);
            let d = differing(&b.genome, p.genome);
            assert!(d <= 1);
            changed_once += d;
        }
        // A redraw equal to the old weight has probability zero.
        assert_eq!(changed_once, 25);
        assert_eq!(
            born.iter().map(|b| b.id).collect::<Vec<_>>(),
            (25..50).collect::<Vec<_>>()
        );
        assert_eq!(born, breed(&view, 0, 25, &s), "deterministic");
    }

    #[test]
    fn afpo_adds_one_random_newcomer_of_age_zero() {
        let s = Streams::new(1, Method::Afpo, 2);
        let g = random_individual(0, Preset::Original, &s).genome;
        let view = [Parent {
            id: 0,
            age: 7,
            genome: &g,
        }; 3];
        let born = breed(&view, 1, 10, &s);
        assert_eq!(born.len(), 4);
        let newcomer = &born[3];
        assert_eq!(newcomer.id, 13);
        assert_eq!(newcomer.parent_id, None);
        assert_eq!(newcomer.age, 0);
        assert_eq!(newcomer.genome.preset(), Preset::Original);
        assert!(differing(&newcomer.genome, &g) > 1);
        assert!(born[..3].iter().all(|b| b.age == 7));
    }
}
