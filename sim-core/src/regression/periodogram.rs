//! Starting frequencies for sine terms: the highest peaks of the periodogram of a residual on
//! (unevenly spaced) points s in [0, 1], on a grid of a quarter cycle over the series up to a
//! highest frequency. The grid is searched coarse to fine: the power at every whole number of
//! cycles, then a quarter-cycle window around each of the highest coarse peaks (three times as
//! many as are wanted), so a third of the grid's frequencies are computed.

use std::collections::BTreeMap;
use std::f64::consts::PI;

/// Grid points per cycle over the series.
const OVERSAMPLE: usize = 4;

/// Coarse peaks refined per peak wanted.
const REFINED_PER_PEAK: usize = 3;

/// `e^{-i w s}` at every point.
fn phasors(s: &[f64], w: f64) -> Vec<(f64, f64)> {
    s.iter().map(|v| ((w * v).cos(), -(w * v).sin())).collect()
}

/// Periodogram power `|sum_i r_i e^{-i w s_i}|^2` at `w = w_first + j*w_step`, `j < count`,
/// given `start = e^{-i w_first s}` and `step = e^{-i w_step s}` at every point.
///
/// Recurrence `e^{-i (w + w_step) s} = e^{-i w s} e^{-i w_step s}`, one complex product per point
/// and frequency. Frequencies in blocks of eight: each point advances its phasor through the
/// block's frequencies, so every frequency's sum still runs over the points in order while the
/// block's sums are independent chains.
fn powers(start: Vec<(f64, f64)>, step: &[(f64, f64)], r: &[f64], count: usize) -> Vec<f64> {
    const BLOCK: usize = 8;
    let mut cur = start;
    let mut power = Vec::with_capacity(count);
    while power.len() < count {
        let m = BLOCK.min(count - power.len());
        let (mut re, mut im) = ([-0.0f64; BLOCK], [-0.0f64; BLOCK]);
        for ((c, st), rv) in cur.iter_mut().zip(step).zip(r) {
            let mut z = *c;
            for j in 0..m {
                re[j] += z.0 * rv;
                im[j] += z.1 * rv;
                z = (z.0 * st.0 - z.1 * st.1, z.0 * st.1 + z.1 * st.0);
            }
            *c = z;
        }
        for j in 0..m {
            power.push(re[j] * re[j] + im[j] * im[j]);
        }
    }
    power
}

/// The `count` highest local maxima of `power` (a map from grid index to power) whose
/// neighbours on the grid `0..k_max` are known, highest first, as grid indices.
fn local_maxima(power: &BTreeMap<usize, f64>, k_max: usize, count: usize) -> Vec<usize> {
    let mut local: Vec<(usize, f64)> = power
        .iter()
        .filter(|&(&k, &p)| {
            let left = k == 0 || power.get(&(k - 1)).is_some_and(|&q| p > q);
            let right = k + 1 == k_max || power.get(&(k + 1)).is_some_and(|&q| p >= q);
            left && right
        })
        .map(|(&k, &p)| (k, p))
        .collect();
    local.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
    local.iter().take(count).map(|(k, _)| *k).collect()
}

/// Angular frequencies (in s) of the `count` highest periodogram peaks of `r` on the points `s`,
/// on the quarter-cycle grid up to `max_cycles` cycles over the series (at most one cycle per 8
/// of the series' `n_full` points).
pub(super) fn peaks(
    s: &[f64],
    r: &[f64],
    max_cycles: usize,
    n_full: usize,
    count: usize,
) -> Vec<f64> {
    let dw = 2.0 * PI / OVERSAMPLE as f64;
    let cycles = max_cycles.min(n_full / 8).max(2);
    let k_max = cycles * OVERSAMPLE;
    // Grid index k is the frequency (k + 1)*dw; whole cycles are k = 4c + 3.
    let whole = |c: usize| OVERSAMPLE * c + OVERSAMPLE - 1;
    let cycle = phasors(s, 2.0 * PI);
    let coarse: BTreeMap<usize, f64> = powers(cycle.clone(), &cycle, r, cycles)
        .into_iter()
        .enumerate()
        .collect();
    let mut known: BTreeMap<usize, f64> = coarse.iter().map(|(&c, &p)| (whole(c), p)).collect();
    let quarter = phasors(s, dw);
    for c in local_maxima(&coarse, cycles, REFINED_PER_PEAK * count) {
        let lo = whole(c).saturating_sub(OVERSAMPLE - 1);
        let hi = (whole(c) + OVERSAMPLE - 1).min(k_max - 1);
        let start = phasors(s, (lo + 1) as f64 * dw);
        let fine = powers(start, &quarter, r, hi - lo + 1);
        for (j, p) in fine.into_iter().enumerate() {
            known.entry(lo + j).or_insert(p);
        }
    }
    local_maxima(&known, k_max, count)
        .into_iter()
        .map(|k| (k + 1) as f64 * dw)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every frequency of the quarter-cycle grid, for comparison.
    fn full_grid(s: &[f64], r: &[f64], cycles: usize, count: usize) -> Vec<f64> {
        let dw = 2.0 * PI / OVERSAMPLE as f64;
        let k_max = cycles * OVERSAMPLE;
        let step = phasors(s, dw);
        let power: BTreeMap<usize, f64> = powers(step.clone(), &step, r, k_max)
            .into_iter()
            .enumerate()
            .collect();
        local_maxima(&power, k_max, count)
            .into_iter()
            .map(|k| (k + 1) as f64 * dw)
            .collect()
    }

    #[test]
    fn coarse_to_fine_finds_the_full_grids_peaks() {
        let s: Vec<f64> = (0..400)
            .map(|i| (f64::from(i) + 0.37 * f64::from(i % 7) / 7.0) / 400.0)
            .collect();
        let r: Vec<f64> = s
            .iter()
            .map(|v| {
                1.0 * (2.0 * PI * 12.25 * v).sin()
                    + 0.6 * (2.0 * PI * 40.5 * v + 0.3).sin()
                    + 0.3 * (2.0 * PI * 3.75 * v).cos()
                    + 0.2 * (2.0 * PI * 95.0 * v).sin()
            })
            .collect();
        let fast = peaks(&s, &r, 300, 10_000, 4);
        let full = full_grid(&s, &r, 300, 4);
        // The three highest peaks are the full grid's; the fourth is the weakest sine, where
        // the full grid's fourth is a side lobe of the strongest.
        for (a, b) in fast.iter().zip(&full).take(3) {
            assert!((a - b).abs() < 1e-9, "{fast:?} vs {full:?}");
        }
        let cycles: Vec<f64> = fast.iter().map(|w| w / (2.0 * PI)).collect();
        for (got, want) in cycles.iter().zip([12.25, 40.5, 3.75, 95.0]) {
            assert!((got - want).abs() < 1e-9, "{cycles:?}");
        }
    }
}
