//! Expression trees over the paper's operator set, their protected evaluation, size and depth, and
//! their infix form (which sympy's `sympify` reads with the variable `t`).

use std::fmt;

/// A unary operator of the paper's set.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Unary {
    Sin,
    Cos,
    Tan,
    Exp,
    /// Natural logarithm; NaN for arguments <= 0.
    Log,
}

/// A binary operator of the paper's set.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Binary {
    Add,
    Sub,
    Mul,
    /// Division; NaN when the divisor is 0.
    Div,
    /// Power; NaN for a negative base or for 0 to a negative power.
    Pow,
}

impl Unary {
    /// Every unary operator, in printing order.
    pub const ALL: [Unary; 5] = [Unary::Sin, Unary::Cos, Unary::Tan, Unary::Exp, Unary::Log];

    /// The function name in infix form.
    pub fn name(self) -> &'static str {
        match self {
            Unary::Sin => "sin",
            Unary::Cos => "cos",
            Unary::Tan => "tan",
            Unary::Exp => "exp",
            Unary::Log => "log",
        }
    }

    /// Protected evaluation (PySR semantics: an invalid argument gives NaN).
    pub fn apply(self, a: f64) -> f64 {
        match self {
            Unary::Sin => a.sin(),
            Unary::Cos => a.cos(),
            Unary::Tan => a.tan(),
            Unary::Exp => a.exp(),
            Unary::Log => {
                if a > 0.0 {
                    a.ln()
                } else {
                    f64::NAN
                }
            }
        }
    }
}

impl Binary {
    /// Every binary operator.
    pub const ALL: [Binary; 5] = [
        Binary::Add,
        Binary::Sub,
        Binary::Mul,
        Binary::Div,
        Binary::Pow,
    ];

    /// Protected evaluation (PySR semantics: an invalid argument gives NaN).
    pub fn apply(self, a: f64, b: f64) -> f64 {
        match self {
            Binary::Add => a + b,
            Binary::Sub => a - b,
            Binary::Mul => a * b,
            Binary::Div => {
                if b == 0.0 {
                    f64::NAN
                } else {
                    a / b
                }
            }
            Binary::Pow => {
                if a < 0.0 || (a == 0.0 && b < 0.0) {
                    f64::NAN
                } else {
                    a.powf(b)
                }
            }
        }
    }

    fn symbol(self) -> &'static str {
        match self {
            Binary::Add => "+",
            Binary::Sub => "-",
            Binary::Mul => "*",
            Binary::Div => "/",
            Binary::Pow => "**",
        }
    }

    /// Binding strength for printing: higher binds tighter.
    fn precedence(self) -> u8 {
        match self {
            Binary::Add | Binary::Sub => 1,
            Binary::Mul | Binary::Div => 2,
            Binary::Pow => 3,
        }
    }
}

/// An equation x(t): a tree of operators over the variable `t` and constants.
#[derive(Debug, Clone, PartialEq)]
pub enum Expr {
    /// The variable: the step index.
    T,
    /// A constant.
    Const(f64),
    /// A unary operator applied to a subtree.
    Unary(Unary, Box<Expr>),
    /// A binary operator applied to two subtrees.
    Binary(Binary, Box<Expr>, Box<Expr>),
}

/// Shorthand constructors, used by the engines to build skeletons.
impl Expr {
    /// A constant leaf.
    pub fn c(v: f64) -> Expr {
        Expr::Const(v)
    }

    /// `op(a)`.
    pub fn un(op: Unary, a: Expr) -> Expr {
        Expr::Unary(op, Box::new(a))
    }

    /// `a op b`.
    pub fn bin(op: Binary, a: Expr, b: Expr) -> Expr {
        Expr::Binary(op, Box::new(a), Box::new(b))
    }

    /// `a + b`.
    pub fn plus(a: Expr, b: Expr) -> Expr {
        Expr::bin(Binary::Add, a, b)
    }

    /// `a * b`.
    pub fn times(a: Expr, b: Expr) -> Expr {
        Expr::bin(Binary::Mul, a, b)
    }

    /// The value at `t` (protected: invalid operations give NaN, overflow gives infinity).
    pub fn eval(&self, t: f64) -> f64 {
        match self {
            Expr::T => t,
            Expr::Const(v) => *v,
            Expr::Unary(op, a) => op.apply(a.eval(t)),
            Expr::Binary(op, a, b) => op.apply(a.eval(t), b.eval(t)),
        }
    }

    /// The values at every `t` (node by node over the whole series: same values as [`Expr::eval`],
    /// faster on long series).
    pub fn eval_all(&self, ts: &[f64]) -> Vec<f64> {
        match self {
            Expr::T => ts.to_vec(),
            Expr::Const(v) => vec![*v; ts.len()],
            Expr::Unary(op, a) => {
                let mut v = a.eval_all(ts);
                v.iter_mut().for_each(|x| *x = op.apply(*x));
                v
            }
            Expr::Binary(op, a, b) => {
                let mut v = a.eval_all(ts);
                let w = b.eval_all(ts);
                v.iter_mut()
                    .zip(&w)
                    .for_each(|(x, y)| *x = op.apply(*x, *y));
                v
            }
        }
    }

    /// Complexity as PySR counts it by default: every node (operator, variable, constant) is 1.
    pub fn size(&self) -> u32 {
        match self {
            Expr::T | Expr::Const(_) => 1,
            Expr::Unary(_, a) => 1 + a.size(),
            Expr::Binary(_, a, b) => 1 + a.size() + b.size(),
        }
    }

    /// Depth of the tree; a single leaf has depth 1 (as in SymbolicRegression.jl).
    pub fn depth(&self) -> u32 {
        match self {
            Expr::T | Expr::Const(_) => 1,
            Expr::Unary(_, a) => 1 + a.depth(),
            Expr::Binary(_, a, b) => 1 + a.depth().max(b.depth()),
        }
    }

    /// The tokens of a pre-order traversal (operators, `t`, constants), as the paper's
    /// "equation length" counts them.
    pub fn preorder(&self) -> Vec<String> {
        let mut out = Vec::new();
        self.preorder_into(&mut out);
        out
    }

    fn preorder_into(&self, out: &mut Vec<String>) {
        match self {
            Expr::T => out.push("t".to_owned()),
            Expr::Const(v) => out.push(format_constant(*v)),
            Expr::Unary(op, a) => {
                out.push(op.name().to_owned());
                a.preorder_into(out);
            }
            Expr::Binary(op, a, b) => {
                out.push(op.symbol().to_owned());
                a.preorder_into(out);
                b.preorder_into(out);
            }
        }
    }

    /// Names of the operators used, once per occurrence, in pre-order.
    pub fn operators(&self) -> Vec<&'static str> {
        let mut out = Vec::new();
        self.operators_into(&mut out);
        out
    }

    fn operators_into(&self, out: &mut Vec<&'static str>) {
        match self {
            Expr::T | Expr::Const(_) => {}
            Expr::Unary(op, a) => {
                out.push(op.name());
                a.operators_into(out);
            }
            Expr::Binary(op, a, b) => {
                out.push(match op {
                    Binary::Pow => "pow",
                    other => other.symbol(),
                });
                a.operators_into(out);
                b.operators_into(out);
            }
        }
    }

    /// Whether any constant is NaN or infinite (such a tree cannot be printed faithfully).
    pub fn has_nonfinite_constant(&self) -> bool {
        match self {
            Expr::T => false,
            Expr::Const(v) => !v.is_finite(),
            Expr::Unary(_, a) => a.has_nonfinite_constant(),
            Expr::Binary(_, a, b) => a.has_nonfinite_constant() || b.has_nonfinite_constant(),
        }
    }

    /// The constants in pre-order (the order [`Expr::with_constants`] replaces them in).
    pub fn constants(&self) -> Vec<f64> {
        let mut out = Vec::new();
        self.constants_into(&mut out);
        out
    }

    fn constants_into(&self, out: &mut Vec<f64>) {
        match self {
            Expr::T => {}
            Expr::Const(v) => out.push(*v),
            Expr::Unary(_, a) => a.constants_into(out),
            Expr::Binary(_, a, b) => {
                a.constants_into(out);
                b.constants_into(out);
            }
        }
    }

    /// The same tree with its constants replaced, in pre-order, by `values` (constants beyond
    /// the end of `values` are kept).
    pub fn with_constants(&self, values: &[f64]) -> Expr {
        let mut next = 0;
        self.replace_constants(values, &mut next)
    }

    fn replace_constants(&self, values: &[f64], next: &mut usize) -> Expr {
        match self {
            Expr::T => Expr::T,
            Expr::Const(v) => {
                let out = values.get(*next).copied().unwrap_or(*v);
                *next += 1;
                Expr::Const(out)
            }
            Expr::Unary(op, a) => Expr::un(*op, a.replace_constants(values, next)),
            Expr::Binary(op, a, b) => {
                let a = a.replace_constants(values, next);
                let b = b.replace_constants(values, next);
                Expr::bin(*op, a, b)
            }
        }
    }

    /// Whether the variable `t` occurs in the tree.
    pub fn has_variable(&self) -> bool {
        match self {
            Expr::T => true,
            Expr::Const(_) => false,
            Expr::Unary(_, a) => a.has_variable(),
            Expr::Binary(_, a, b) => a.has_variable() || b.has_variable(),
        }
    }

    /// The tree's shape with every constant written `c`: equal for trees that differ only in
    /// their constants.
    pub fn shape_key(&self) -> String {
        match self {
            Expr::T => "t".to_owned(),
            Expr::Const(_) => "c".to_owned(),
            Expr::Unary(op, a) => format!("{}({})", op.name(), a.shape_key()),
            Expr::Binary(op, a, b) => {
                format!("({}{}{})", a.shape_key(), op.symbol(), b.shape_key())
            }
        }
    }

    /// Writes the infix form. `leading`: this subtree starts the whole form, a parenthesised
    /// group or a function argument, so a negative constant at its start can be written with a
    /// plain minus (the parser folds `-c` into the constant) unless it is the base of a pow.
    fn write_infix(
        &self,
        f: &mut fmt::Formatter<'_>,
        parent: u8,
        right: bool,
        leading: bool,
    ) -> fmt::Result {
        match self {
            Expr::T => f.write_str("t"),
            Expr::Const(v) => {
                let s = format_constant(*v);
                if s.starts_with('-') && !(leading && parent != 3) {
                    write!(f, "({s})")
                } else {
                    f.write_str(&s)
                }
            }
            Expr::Unary(op, a) => {
                write!(f, "{}(", op.name())?;
                a.write_infix(f, 0, false, true)?;
                f.write_str(")")
            }
            Expr::Binary(op, a, b) => {
                let p = op.precedence();
                // Parenthesise when the parent binds tighter, or on the right of a
                // non-associative operator of the same strength (a - (b + c), a / (b * c)), or on
                // the left of pow (which associates to the right).
                let needs = p < parent
                    || (p == parent && right && parent != 3)
                    || (p == parent && !right && parent == 3);
                if needs {
                    f.write_str("(")?;
                }
                a.write_infix(f, p, false, needs || leading)?;
                match op {
                    Binary::Add | Binary::Sub => write!(f, " {} ", op.symbol())?,
                    _ => f.write_str(op.symbol())?,
                }
                b.write_infix(f, p, true, false)?;
                if needs {
                    f.write_str(")")?;
                }
                Ok(())
            }
        }
    }
}

/// The infix form: `+ - * /`, `**` for pow, `sin(..)` etc., the variable `t`, constants printed
/// with the shortest digits that read back to the same `f64` (negative ones in parentheses).
impl fmt::Display for Expr {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        self.write_infix(f, 0, false, true)
    }
}

/// The shortest decimal that parses back to exactly `v`; scientific notation outside
/// 1e-4 ..= 1e15 so that no constant prints as a long run of zeros.
pub fn format_constant(v: f64) -> String {
    let a = v.abs();
    if v == 0.0 {
        "0".to_owned()
    } else if (1e-4..1e15).contains(&a) {
        let s = format!("{v}");
        if s.contains('.') { s } else { format!("{s}.0") }
    } else {
        format!("{v:e}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn protected_operators_give_nan() {
        assert!(Unary::Log.apply(-1.0).is_nan());
        assert!(Unary::Log.apply(0.0).is_nan());
        assert!(Binary::Div.apply(1.0, 0.0).is_nan());
        assert!(Binary::Pow.apply(-2.0, 3.0).is_nan());
        assert!(Binary::Pow.apply(0.0, -1.0).is_nan());
        assert_eq!(Binary::Pow.apply(2.0, 3.0), 8.0);
        assert!(Unary::Exp.apply(1e4).is_infinite());
    }

    #[test]
    fn size_depth_and_printing() {
        // 0.5*t + sin(t*0.01)
        let e = Expr::plus(
            Expr::times(Expr::c(0.5), Expr::T),
            Expr::un(Unary::Sin, Expr::times(Expr::T, Expr::c(0.01))),
        );
        assert_eq!(e.size(), 8);
        assert_eq!(e.depth(), 4);
        assert_eq!(e.to_string(), "0.5*t + sin(t*0.01)");
        assert_eq!(e.preorder().len() as u32, e.size());
        let neg = Expr::bin(
            Binary::Sub,
            Expr::T,
            Expr::plus(Expr::c(-1.5), Expr::bin(Binary::Pow, Expr::T, Expr::c(2.0))),
        );
        assert_eq!(neg.to_string(), "t - (-1.5 + t**2.0)");
        // A leading negative constant reads back as the same tree, except as a pow's base.
        let lead = Expr::times(
            Expr::c(-0.5),
            Expr::un(Unary::Exp, Expr::times(Expr::c(-2e-3), Expr::T)),
        );
        assert_eq!(lead.to_string(), "-0.5*exp(-0.002*t)");
        let base = Expr::bin(Binary::Pow, Expr::c(-2.0), Expr::T);
        assert_eq!(base.to_string(), "(-2.0)**t");
        let mid = Expr::times(Expr::T, Expr::c(-3.0));
        assert_eq!(mid.to_string(), "t*(-3.0)");
        for e in [neg, lead, base, mid] {
            assert_eq!(crate::regression::parse(&e.to_string()).unwrap(), e, "{e}");
        }
    }

    #[test]
    fn constants_print_exactly() {
        for v in [1.0, 0.1, 1.0 / 3.0, 2.5e-9, -7.25e20, 123456.789, 1e-4] {
            let s = format_constant(v);
            assert_eq!(s.parse::<f64>().unwrap(), v, "{s}");
        }
    }
}
