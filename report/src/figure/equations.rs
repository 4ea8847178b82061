//! The equations of the sample PRECOG trial's Pareto fronts every 10 generations, read with
//! sim-core's parser: the data behind Figures 8 ([`super::operators`]) and 9
//! ([`super::lengths`]).

use std::collections::BTreeMap;

use super::{every_tenth, pareto_front, sample_trial};
use crate::load::Run;
use results::Method;

/// The parsed front equations of one generation (at least one equation).
#[derive(Debug, Clone)]
pub struct Generation {
    /// The generation.
    pub generation: u32,
    /// Robots on its front.
    pub front_size: usize,
    /// Occurrences of each operator in its equations.
    pub counts: BTreeMap<String, usize>,
    /// Pre-order lengths of its x(t) equations.
    pub x_lengths: Vec<f64>,
    /// Pre-order lengths of its y(t) equations.
    pub y_lengths: Vec<f64>,
}

impl Generation {
    /// The lengths of all its equations, x(t) first.
    pub fn lengths(&self) -> Vec<f64> {
        self.x_lengths
            .iter()
            .chain(&self.y_lengths)
            .copied()
            .collect()
    }
}

/// The front equations of the sample PRECOG trial.
#[derive(Debug, Clone, Default)]
pub struct Equations {
    /// The sample trial, `None` when the run has no PRECOG trial.
    pub trial: Option<u32>,
    /// The generations drawn that have equations, in order.
    pub generations: Vec<Generation>,
    /// Front robots or equations not found in evaluations.csv.
    pub absent: usize,
    /// The equations that could not be parsed, as parse errors.
    pub bad: Vec<String>,
}

impl Equations {
    /// Notes shared by both figures when there is nothing to draw.
    pub fn nothing_to_draw(&self) -> Option<String> {
        match self.trial {
            None => Some("no PRECOG trial: AFPO fits no equations during evolution".into()),
            Some(t) if self.generations.is_empty() => {
                Some(format!("precog trial {t}: no equations on its fronts"))
            }
            Some(_) => None,
        }
    }
}

/// Reads the front equations of every 10th generation of the sample PRECOG trial.
pub fn data(run: &Run) -> Equations {
    let Some(trial) = sample_trial(run, Method::Precog) else {
        return Equations::default();
    };
    let mut out = Equations {
        trial: Some(trial.number),
        ..Equations::default()
    };
    let last = trial.last_generation().unwrap_or(0);
    for g in every_tenth(last) {
        let members = trial.survivors_of(g);
        let valid: Vec<(u64, f64, f64)> = members
            .iter()
            .filter_map(|m| Some((m.id, m.efficacy, m.predictability.filter(|p| !p.is_nan())?)))
            .collect();
        let front: Vec<u64> = pareto_front(&valid)
            .into_iter()
            .map(|i| valid[i].0)
            .collect();
        let mut counts: BTreeMap<String, usize> = BTreeMap::new();
        let (mut lx, mut ly) = (Vec::new(), Vec::new());
        for id in &front {
            let Some(e) = trial.evaluations.get(id) else {
                out.absent += 1;
                continue;
            };
            for (eq, sink) in [(e.eq_x(), &mut lx), (e.eq_y(), &mut ly)] {
                let Some(text) = eq else {
                    out.absent += 1;
                    continue;
                };
                match sim_core::regression::parse(text) {
                    Ok(expr) => {
                        for op in expr.operators() {
                            *counts.entry(op.to_string()).or_insert(0) += 1;
                        }
                        sink.push(expr.preorder().len() as f64);
                    }
                    Err(err) => out.bad.push(err.to_string()),
                }
            }
        }
        if lx.is_empty() && ly.is_empty() {
            continue;
        }
        out.generations.push(Generation {
            generation: g,
            front_size: front.len(),
            counts,
            x_lengths: lx,
            y_lengths: ly,
        });
    }
    out
}
/// `infix` with every numeric constant rounded to 4 significant digits, for the page (the CSV
/// files keep the fitted text in full precision).
pub fn rounded(infix: &str) -> String {
    let chars: Vec<char> = infix.chars().collect();
    let mut out = String::with_capacity(infix.len());
    let mut i = 0;
    while i < chars.len() {
        let c = chars[i];
        let starts_number = (c.is_ascii_digit()
            || (c == '.' && chars.get(i + 1).is_some_and(char::is_ascii_digit)))
            && !(i > 0 && (chars[i - 1].is_alphanumeric() || chars[i - 1] == '_'));
        if !starts_number {
            out.push(c);
            i += 1;
            continue;
        }
        let start = i;
        while i < chars.len() && (chars[i].is_ascii_digit() || chars[i] == '.') {
            i += 1;
        }
        if i < chars.len() && (chars[i] == 'e' || chars[i] == 'E') {
            let mut j = i + 1;
            if j < chars.len() && (chars[j] == '+' || chars[j] == '-') {
                j += 1;
            }
            if j < chars.len() && chars[j].is_ascii_digit() {
                while j < chars.len() && chars[j].is_ascii_digit() {
                    j += 1;
                }
                i = j;
            }
        }
        let text: String = chars[start..i].iter().collect();
        match text.parse::<f64>() {
            Ok(v) => out.push_str(&significant(v, 4)),
            Err(_) => out.push_str(&text),
        }
    }
    out
}

/// `v` to `digits` significant digits, without trailing zeros; exponent form outside
/// [1e-3, 1e5).
fn significant(v: f64, digits: usize) -> String {
    if v == 0.0 || !v.is_finite() {
        return format!("{v}");
    }
    let trim = |s: String| -> String {
        if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            s
        }
    };
    let exp = v.abs().log10().floor() as i32;
    if (-3..5).contains(&exp) {
        let decimals = (digits as i32 - 1 - exp).max(0) as usize;
        trim(format!("{v:.decimals$}"))
    } else {
        let text = format!("{v:.prec$e}", prec = digits - 1);
        let (mantissa, e) = text.split_once('e').unwrap_or((&text, "0"));
        format!("{}e{e}", trim(mantissa.to_string()))
    }
}

#[cfg(test)]
mod tests {
    use super::rounded;

    #[test]
    fn constants_are_rounded_to_four_significant_digits() {
        assert_eq!(
            rounded("0.123456789*sin(t*0.0123456 + 1.5) + (t*(2.34567e-6*t + (-0.004)) + 18)"),
            "0.1235*sin(t*0.01235 + 1.5) + (t*(2.346e-6*t + (-0.004)) + 18)"
        );
        assert_eq!(rounded("x1 + 123456.7"), "x1 + 1.235e5");
        assert_eq!(rounded("t"), "t");
        assert_eq!(rounded("3.99999"), "4");
    }
}
