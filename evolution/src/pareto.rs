//! Two-objective Pareto dominance with its tie rule (equal in both objectives: the newer robot
//! dominates), and the non-dominated set. Selection during evolution and the report's fronts both
//! use it, so a front drawn is the front selected.

/// One member as selection sees it: two objectives, both to maximise, and its id (higher = newer).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Objectives {
    /// The robot id, unique within the trial; a higher id was born later.
    pub id: u64,
    /// First objective (task efficacy).
    pub a: f64,
    /// Second objective (PRECOG: predictability; AFPO: minus the age).
    pub b: f64,
}

impl Objectives {
    /// Objectives with NaN read as the worst value, so that every pair is comparable.
    pub fn new(id: u64, a: f64, b: f64) -> Self {
        let worst = |v: f64| if v.is_nan() { f64::NEG_INFINITY } else { v };
        Objectives {
            id,
            a: worst(a),
            b: worst(b),
        }
    }
}

/// `p` dominates `q`: at least as good in both objectives and better in one; when the two are
/// equal in both, the newer (higher id) one dominates.
pub fn dominates(p: &Objectives, q: &Objectives) -> bool {
    p.a >= q.a && p.b >= q.b && (p.a > q.a || p.b > q.b || p.id > q.id)
}

/// Indices (ascending) of the members no other member dominates.
pub fn non_dominated(points: &[Objectives]) -> Vec<usize> {
    (0..points.len())
        .filter(|&i| {
            !points
                .iter()
                .enumerate()
                .any(|(j, p)| j != i && dominates(p, &points[i]))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dominance_and_ties() {
        let p = Objectives::new(1, 2.0, 3.0);
        assert!(dominates(&p, &Objectives::new(2, 1.0, 3.0)));
        assert!(dominates(&p, &Objectives::new(2, 2.0, 2.0)));
        assert!(!dominates(&p, &Objectives::new(2, 3.0, 1.0)));
        assert!(!dominates(&Objectives::new(2, 3.0, 1.0), &p));
        // Equal in both: the newer survives.
        let twin = Objectives::new(5, 2.0, 3.0);
        assert!(dominates(&twin, &p));
        assert!(!dominates(&p, &twin));
        assert!(!dominates(&p, &p));
    }

    #[test]
    fn nan_is_worst() {
        let nan = Objectives::new(9, f64::NAN, 1.0);
        let p = Objectives::new(1, -1e300, 1.0);
        assert!(dominates(&p, &nan));
        let inf = Objectives::new(3, 1.0, f64::NEG_INFINITY);
        assert!(dominates(&Objectives::new(0, 1.0, -5.0), &inf));
    }

    #[test]
    fn front_of_a_small_set() {
        let pts = [
            Objectives::new(0, 1.0, 5.0),
            Objectives::new(1, 2.0, 4.0),
            Objectives::new(2, 1.5, 3.0),
            Objectives::new(3, 3.0, 1.0),
            Objectives::new(4, 3.0, 1.0),
        ];
        assert_eq!(non_dominated(&pts), vec![0, 1, 4]);
    }
}
