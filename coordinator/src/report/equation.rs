//! Reading the infix equations of a run (`eq_x`, `eq_y` of `evaluations.csv`) into expression
//! trees, to count their operators (Figure 8) and the length of their pre-order traversal
//! (Figure 9).
//!
//! The syntax is the one sympy's `sympify` reads: numbers, the variable `t`, `+ - * /`, power as
//! `^` or `**` (right-associative, binding tighter than a leading minus: `-t^2 = -(t^2)`), and
//! function calls such as `sin(...)` or `pow(a, b)`. A minus in front of a number literal is part
//! of that constant (`-0.5` is one node, as PySR's constants are); in front of anything else it is
//! a unary `-` node.

use std::collections::BTreeMap;

use thiserror::Error;

/// An equation that could not be read.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
#[error("cannot parse equation {text:?} at character {position}: {reason}")]
pub struct ParseError {
    /// The equation as written.
    pub text: String,
    /// 0-based character position of the problem.
    pub position: usize,
    /// What was expected or found.
    pub reason: String,
}

/// An expression tree.
#[derive(Debug, Clone, PartialEq)]
pub enum Expr {
    /// A numeric constant.
    Constant(f64),
    /// A variable or named constant (`t`).
    Symbol(String),
    /// An operator or function applied to its operands; `name` is normalised (`pow` for `^`,
    /// `**` and `pow(...)`).
    Apply { name: String, args: Vec<Expr> },
}

impl Expr {
    /// Number of nodes, i.e. the length of the pre-order traversal.
    pub fn preorder_length(&self) -> usize {
        match self {
            Expr::Constant(_) | Expr::Symbol(_) => 1,
            Expr::Apply { args, .. } => 1 + args.iter().map(Expr::preorder_length).sum::<usize>(),
        }
    }

    /// Adds every operator occurrence of this tree to `counts`.
    pub fn count_operators(&self, counts: &mut BTreeMap<String, usize>) {
        if let Expr::Apply { name, args } = self {
            *counts.entry(name.clone()).or_insert(0) += 1;
            for a in args {
                a.count_operators(counts);
            }
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
enum Token {
    Number(f64),
    Ident(String),
    Op(char),
    Pow,
    Open,
    Close,
    Comma,
}

fn tokenize(text: &str) -> Result<Vec<(usize, Token)>, ParseError> {
    let chars: Vec<char> = text.chars().collect();
    let err = |position: usize, reason: String| ParseError {
        text: text.to_string(),
        position,
        reason,
    };
    let mut tokens = Vec::new();
    let mut i = 0;
    while i < chars.len() {
        let c = chars[i];
        let start = i;
        match c {
            ' ' | '\t' => i += 1,
            '0'..='9' | '.' => {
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
                let literal: String = chars[start..i].iter().collect();
                let value = literal
                    .parse::<f64>()
                    .map_err(|_| err(start, format!("bad number {literal:?}")))?;
                tokens.push((start, Token::Number(value)));
            }
            c if c.is_alphabetic() || c == '_' => {
                while i < chars.len() && (chars[i].is_alphanumeric() || chars[i] == '_') {
                    i += 1;
                }
                tokens.push((start, Token::Ident(chars[start..i].iter().collect())));
            }
            '*' if chars.get(i + 1) == Some(&'*') => {
                tokens.push((start, Token::Pow));
                i += 2;
            }
            '^' => {
                tokens.push((start, Token::Pow));
                i += 1;
            }
            '+' | '-' | '*' | '/' => {
                tokens.push((start, Token::Op(c)));
                i += 1;
            }
            '(' => {
                tokens.push((start, Token::Open));
                i += 1;
            }
            ')' => {
                tokens.push((start, Token::Close));
                i += 1;
            }
            ',' => {
                tokens.push((start, Token::Comma));
                i += 1;
            }
            other => return Err(err(start, format!("unexpected character {other:?}"))),
        }
    }
    Ok(tokens)
}

struct Parser<'a> {
    text: &'a str,
    tokens: Vec<(usize, Token)>,
    pos: usize,
}

impl Parser<'_> {
    fn peek(&self) -> Option<&Token> {
        self.tokens.get(self.pos).map(|(_, t)| t)
    }

    fn error(&self, reason: &str) -> ParseError {
        ParseError {
            text: self.text.to_string(),
            position: self
                .tokens
                .get(self.pos)
                .map_or(self.text.chars().count(), |(p, _)| *p),
            reason: reason.to_string(),
        }
    }

    fn expr(&mut self) -> Result<Expr, ParseError> {
        let mut left = self.term()?;
        while let Some(Token::Op(op @ ('+' | '-'))) = self.peek() {
            let name = op.to_string();
            self.pos += 1;
            let right = self.term()?;
            left = Expr::Apply {
                name,
                args: vec![left, right],
            };
        }
        Ok(left)
    }

    fn term(&mut self) -> Result<Expr, ParseError> {
        let mut left = self.unary()?;
        while let Some(Token::Op(op @ ('*' | '/'))) = self.peek() {
            let name = op.to_string();
            self.pos += 1;
            let right = self.unary()?;
            left = Expr::Apply {
                name,
                args: vec![left, right],
            };
        }
        Ok(left)
    }

    fn unary(&mut self) -> Result<Expr, ParseError> {
        match self.peek() {
            Some(Token::Op('-')) => {
                self.pos += 1;
                let operand = self.unary()?;
                Ok(match operand {
                    Expr::Constant(v) => Expr::Constant(-v),
                    other => Expr::Apply {
                        name: "-".to_string(),
                        args: vec![other],
                    },
                })
            }
            Some(Token::Op('+')) => {
                self.pos += 1;
                self.unary()
            }
            _ => self.power(),
        }
    }

    fn power(&mut self) -> Result<Expr, ParseError> {
        let base = self.atom()?;
        if let Some(Token::Pow) = self.peek() {
            self.pos += 1;
            let exponent = self.unary()?;
            return Ok(Expr::Apply {
                name: "pow".to_string(),
                args: vec![base, exponent],
            });
        }
        Ok(base)
    }

    fn atom(&mut self) -> Result<Expr, ParseError> {
        let token = self.peek().cloned();
        match token {
            Some(Token::Number(v)) => {
                self.pos += 1;
                Ok(Expr::Constant(v))
            }
            Some(Token::Ident(name)) => {
                self.pos += 1;
                if self.peek() != Some(&Token::Open) {
                    return Ok(Expr::Symbol(name));
                }
                self.pos += 1;
                let mut args = vec![self.expr()?];
                while self.peek() == Some(&Token::Comma) {
                    self.pos += 1;
                    args.push(self.expr()?);
                }
                self.expect_close()?;
                Ok(Expr::Apply { name, args })
            }
            Some(Token::Open) => {
                self.pos += 1;
                let inner = self.expr()?;
                self.expect_close()?;
                Ok(inner)
            }
            _ => Err(self.error("expected a number, a name or '('")),
        }
    }

    fn expect_close(&mut self) -> Result<(), ParseError> {
        if self.peek() == Some(&Token::Close) {
            self.pos += 1;
            Ok(())
        } else {
            Err(self.error("expected ')'"))
        }
    }
}

/// Parses an infix equation such as `0.0021*t + sin(t*0.013)`.
pub fn parse(text: &str) -> Result<Expr, ParseError> {
    let tokens = tokenize(text)?;
    let mut parser = Parser {
        text,
        tokens,
        pos: 0,
    };
    let expr = parser.expr()?;
    if parser.pos != parser.tokens.len() {
        return Err(parser.error("unexpected text after the equation"));
    }
    Ok(expr)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ops(text: &str) -> BTreeMap<String, usize> {
        let mut counts = BTreeMap::new();
        parse(text).unwrap().count_operators(&mut counts);
        counts
    }

    #[test]
    fn lengths_in_preorder() {
        assert_eq!(parse("t").unwrap().preorder_length(), 1);
        assert_eq!(parse("-0.5").unwrap().preorder_length(), 1);
        assert_eq!(
            parse("0.0021*t + sin(t*0.013)").unwrap().preorder_length(),
            8
        );
        assert_eq!(parse("-t^2").unwrap().preorder_length(), 4);
        assert_eq!(parse("pow(t, 0.33)").unwrap().preorder_length(), 3);
        assert_eq!(parse("(t)").unwrap().preorder_length(), 1);
    }

    #[test]
    fn operators_counted_and_normalised() {
        let c = ops("t**2 + t^3 - pow(t, 1.5e-1) / exp(log(t)) * cos(tan(t))");
        assert_eq!(c["pow"], 3);
        assert_eq!(c["+"], 1);
        assert_eq!(c["-"], 1);
        assert_eq!(c["/"], 1);
        assert_eq!(c["*"], 1);
        assert_eq!(c["exp"], 1);
        assert_eq!(c["log"], 1);
        assert_eq!(c["cos"], 1);
        assert_eq!(c["tan"], 1);
    }

    #[test]
    fn precedence_and_associativity() {
        // 2^3^2 = 2^(3^2); 1 - 2 - 3 = (1 - 2) - 3; -t^2 = -(t^2).
        let e = parse("2^3^2").unwrap();
        let Expr::Apply { args, .. } = e else {
            panic!()
        };
        assert_eq!(args[0], Expr::Constant(2.0));
        let e = parse("1 - 2 - 3").unwrap();
        let Expr::Apply { args, .. } = e else {
            panic!()
        };
        assert!(matches!(&args[0], Expr::Apply { name, .. } if name == "-"));
        assert!(matches!(parse("-t^2").unwrap(), Expr::Apply { name, .. } if name == "-"));
        assert_eq!(parse("1e-3*t").unwrap().preorder_length(), 3);
    }

    #[test]
    fn bad_equations_are_errors_with_a_position() {
        let e = parse("t + ").unwrap_err();
        assert_eq!(e.position, 4);
        assert!(parse("sin(t").is_err());
        assert!(parse("t $ 2").unwrap_err().reason.contains('$'));
        assert!(parse("t t").is_err());
        assert!(parse("").is_err());
    }
}
