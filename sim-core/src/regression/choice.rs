//! Model choice: the Pareto front of candidate equations over (complexity, loss) and PySR's default
//! "best" rule for picking one equation from it.

use super::expr::Expr;

/// A scored candidate equation.
#[derive(Debug, Clone, PartialEq)]
pub struct Candidate {
    /// The equation (as printed and read back, so its loss is the printed equation's).
    pub expr: Expr,
    /// Node count of the equation as searched, in the step index (the printed equation's when
    /// t is the step index or starts at 0; see `regression::clock`).
    pub complexity: u32,
    /// Mean squared error on every point (infinite if the equation is non-finite anywhere).
    pub loss: f64,
}

/// The Pareto front: for each complexity the lowest loss, keeping only those that beat every
/// simpler one; sorted by increasing complexity (so strictly decreasing loss). Candidates with a
/// non-finite loss are dropped. Ties keep the earliest candidate, so the front is deterministic.
pub fn pareto_front(candidates: &[Candidate]) -> Vec<Candidate> {
    let mut sorted: Vec<&Candidate> = candidates.iter().filter(|c| c.loss.is_finite()).collect();
    // Stable sort: equal (complexity, loss) keep their input order.
    sorted.sort_by(|a, b| {
        a.complexity
            .cmp(&b.complexity)
            .then(a.loss.total_cmp(&b.loss))
    });
    let mut front: Vec<Candidate> = Vec::new();
    for c in sorted {
        match front.last() {
            Some(last) if c.loss >= last.loss => {}
            _ => front.push(c.clone()),
        }
    }
    front
}

/// PySR's score of each front member: `-d(log loss)/d(complexity)` against the previous member
/// (0 for the first; infinite for a zero loss after a non-zero one).
pub fn scores(front: &[Candidate]) -> Vec<f64> {
    let mut out = Vec::with_capacity(front.len());
    for (i, c) in front.iter().enumerate() {
        if i == 0 {
            out.push(0.0);
            continue;
        }
        let prev = &front[i - 1];
        let dc = f64::from(c.complexity - prev.complexity);
        if c.loss > 0.0 {
            out.push(-(c.loss / prev.loss).ln() / dc);
        } else {
            out.push(f64::INFINITY);
        }
    }
    out
}

/// PySR's "best" rule: among the front members whose loss is at most 1.5 times the lowest loss,
/// the one with the highest score (the first such on ties). `None` for an empty front.
pub fn best_index(front: &[Candidate]) -> Option<usize> {
    let min_loss = front.iter().map(|c| c.loss).fold(f64::INFINITY, f64::min);
    if !min_loss.is_finite() {
        return None;
    }
    let threshold = 1.5 * min_loss;
    let s = scores(front);
    let mut best: Option<usize> = None;
    for (i, c) in front.iter().enumerate() {
        if c.loss <= threshold && best.is_none_or(|b| s[i] > s[b]) {
            best = Some(i);
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cand(complexity: u32, loss: f64) -> Candidate {
        Candidate {
            expr: Expr::c(complexity as f64),
            complexity,
            loss,
        }
    }

    #[test]
    fn front_drops_dominated_and_nonfinite() {
        let cs = [
            cand(5, 2.0),
            cand(1, 10.0),
            cand(3, 12.0),
            cand(5, 1.0),
            cand(7, f64::INFINITY),
            cand(9, f64::NAN),
            cand(11, 0.5),
        ];
        let f = pareto_front(&cs);
        let got: Vec<(u32, f64)> = f.iter().map(|c| (c.complexity, c.loss)).collect();
        assert_eq!(got, vec![(1, 10.0), (5, 1.0), (11, 0.5)]);
    }

    #[test]
    fn best_rule_on_a_hand_made_front() {
        // Min loss 0.02, threshold 0.03: only c13 is eligible, though c5 has the highest score.
        let front = vec![
            cand(1, 1.0),
            cand(3, 0.5),
            cand(5, 0.05),
            cand(9, 0.04),
            cand(13, 0.02),
        ];
        let b = best_index(&front).unwrap();
        assert_eq!(front[b].complexity, 13);

        // Now c5 (0.029) is within 1.5x of 0.02 and has a large score: it wins over c13.
        let front = vec![cand(1, 1.0), cand(3, 0.5), cand(5, 0.029), cand(13, 0.02)];
        let s = scores(&front);
        assert!((s[2] - (-(0.029f64 / 0.5).ln() / 2.0)).abs() < 1e-12);
        assert_eq!(front[best_index(&front).unwrap()].complexity, 5);

        // A zero loss scores infinity and wins.
        let front = vec![cand(1, 1.0), cand(5, 0.0)];
        assert_eq!(best_index(&front), Some(1));
        assert_eq!(best_index(&[]), None);
    }
}
