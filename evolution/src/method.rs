//! The evolutionary methods a run compares.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

/// The two evolutionary methods the experiment compares.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Method {
    /// Efficacy and predictability (symbolic regression of the path).
    Precog,
    /// Age-fitness Pareto optimisation: efficacy and age, the control.
    Afpo,
}

impl Method {
    /// Both methods in their fixed output order.
    pub const ALL: [Method; 2] = [Method::Precog, Method::Afpo];

    /// The method's name in files, seeds and on the command line.
    pub const fn name(self) -> &'static str {
        match self {
            Method::Precog => "precog",
            Method::Afpo => "afpo",
        }
    }

    /// The method's name in prose and figures.
    pub const fn label(self) -> &'static str {
        match self {
            Method::Precog => "PRECOG",
            Method::Afpo => "AFPO",
        }
    }
}

impl fmt::Display for Method {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Method {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "precog" => Ok(Method::Precog),
            "afpo" => Ok(Method::Afpo),
            other => Err(format!(
                "unknown method {other:?} (expected \"precog\" or \"afpo\")"
            )),
        }
    }
}

/// What a method's second objective is, beside task efficacy (which both maximise).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SecondObjective {
    /// Predictability of the path by the fitted equations, maximised (PRECOG).
    Predictability,
    /// Age, minimised: selection sees minus the age (AFPO).
    Age,
}

impl SecondObjective {
    /// Its name in files and figures.
    pub const fn name(self) -> &'static str {
        match self {
            SecondObjective::Predictability => "predictability",
            SecondObjective::Age => "age",
        }
    }
}

/// Which way the second objective runs along a final front sorted by increasing efficacy; the
/// knee search needs it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum KneeDirection {
    /// Falls as efficacy grows (predictability is traded for efficacy).
    Decreasing,
    /// Rises as efficacy grows (older lineages walk further).
    Increasing,
}

/// Everything that differs between the methods, in one place: the trial, breeding and the
/// report read this instead of matching on [`Method`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MethodSpec {
    /// The objective selected on beside efficacy.
    pub second: SecondObjective,
    /// Whether every robot's path is fitted during evolution (otherwise only the knee robot is
    /// fitted, once, after evolution).
    pub fits_during_evolution: bool,
    /// Random newcomers of age 0 added to every generation after the first.
    pub newcomers: u32,
    /// The direction the knee search assumes for the front.
    pub knee_direction: KneeDirection,
}

impl Method {
    /// The method's behaviour.
    pub const fn spec(self) -> MethodSpec {
        match self {
            Method::Precog => MethodSpec {
                second: SecondObjective::Predictability,
                fits_during_evolution: true,
                newcomers: 0,
                knee_direction: KneeDirection::Decreasing,
            },
            Method::Afpo => MethodSpec {
                second: SecondObjective::Age,
                fits_during_evolution: false,
                newcomers: 1,
                knee_direction: KneeDirection::Increasing,
            },
        }
    }
}
