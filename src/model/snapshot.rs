//! The plain-text configuration format, for states from other codes (`memsweep run --initial`)
//! and for exporting memsweep states.
//!
//! ```text
//! # any number of comment lines starting with '#'
//! N 4
//! L 2.2
//! gamma 0.0
//! 0.1 0.2 0.5
//! 1.1 0.3 0.5
//! 0.4 1.5 0.7
//! 1.6 1.7 0.7
//! ```
//! The header gives N, the box side L and the Lees-Edwards strain γ (in any order, one per line);
//! then N lines `x y radius` in real coordinates (the box above is shifted by γL in x, §3).
//! Positions outside [0, L) are accepted and wrapped. A LAMMPS 2D data file in a triclinic box
//! with `xy` tilt converts with a few lines of script: γ = xy/L, then x y and the radius
//! (diameter/2) of each atom.

use super::packing::Packing;
use crate::error::InputError;
use std::fmt::Write as _;

/// Parses the text format; `source` names the file in errors.
pub fn parse_text(text: &str, source: &str) -> Result<Packing, InputError> {
    let mut header = Header::default();
    let mut rows: Vec<(f64, f64, f64)> = Vec::new();
    for (lineno, raw) in text.lines().enumerate() {
        let line = raw.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let at = format!("line {}", lineno + 1);
        let fields: Vec<&str> = line.split_whitespace().collect();
        let key = fields[0].to_ascii_lowercase();
        if rows.is_empty() && matches!(key.as_str(), "n" | "l" | "gamma") {
            header.read(&key, &fields, source, at)?;
            continue;
        }
        rows.push(parse_row(&fields, source, at)?);
    }
    let (l, gamma) = header.checked(rows.len(), source)?;
    let p = Packing {
        box_l: l,
        strain: gamma,
        sx: rows.iter().map(|&(x, y, _)| x - gamma * y).collect(),
        sy: rows.iter().map(|&(_, y, _)| y).collect(),
        radius: rows.iter().map(|&(_, _, r)| r).collect(),
    };
    Ok(p.wrapped())
}

/// The header values read so far (N, L, γ; each optional until checked).
#[derive(Default)]
struct Header {
    n: Option<usize>,
    l: Option<f64>,
    gamma: Option<f64>,
}

impl Header {
    /// Reads a header line `fields` (its lowercase key `key`) at `at`.
    fn read(
        &mut self,
        key: &str,
        fields: &[&str],
        source: &str,
        at: String,
    ) -> Result<(), InputError> {
        if fields.len() != 2 {
            return Err(InputError::new(
                source,
                at,
                format!("header '{}' needs exactly one value", fields[0]),
            ));
        }
        let v = fields[1];
        match key {
            "n" => {
                self.n = Some(v.parse().map_err(|_| {
                    InputError::new(
                        source,
                        at.clone(),
                        format!("N must be a positive integer (got '{v}')"),
                    )
                })?)
            }
            "l" => self.l = Some(parse_f64(v, source, &at, "L")?),
            _ => self.gamma = Some(parse_f64(v, source, &at, "gamma")?),
        }
        Ok(())
    }

    /// L and γ (0 if not given), after checking the header is complete and valid and N matches
    /// the `rows` particle lines read.
    fn checked(&self, rows: usize, source: &str) -> Result<(f64, f64), InputError> {
        let n = self
            .n
            .ok_or_else(|| InputError::new(source, "header N", "is missing"))?;
        let l = self
            .l
            .ok_or_else(|| InputError::new(source, "header L", "is missing"))?;
        let gamma = self.gamma.unwrap_or(0.0);
        if l.is_nan() || l <= 0.0 {
            return Err(InputError::new(
                source,
                "header L",
                format!("must be > 0 (got {l})"),
            ));
        }
        if !(-0.5..=0.5).contains(&gamma) {
            return Err(InputError::new(
                source,
                "header gamma",
                format!("must be in [-0.5, 0.5] (got {gamma})"),
            ));
        }
        if n < 2 || rows != n {
            return Err(InputError::new(
                source,
                "header N",
                format!(
                    "says {n} particles but the file has {} particle lines (need N ≥ 2)",
                    rows
                ),
            ));
        }
        Ok((l, gamma))
    }
}

/// A particle line `x y radius` at `at` (finite numbers, radius > 0).
fn parse_row(fields: &[&str], source: &str, at: String) -> Result<(f64, f64, f64), InputError> {
    if fields.len() != 3 {
        return Err(InputError::new(
            source,
            at,
            format!(
                "expected 'x y radius' (3 numbers), got {} fields",
                fields.len()
            ),
        ));
    }
    let x = parse_f64(fields[0], source, &at, "x")?;
    let y = parse_f64(fields[1], source, &at, "y")?;
    let r = parse_f64(fields[2], source, &at, "radius")?;
    if r <= 0.0 {
        return Err(InputError::new(
            source,
            at,
            format!("radius must be > 0 (got {r})"),
        ));
    }
    Ok((x, y, r))
}

fn parse_f64(v: &str, source: &str, at: &str, what: &str) -> Result<f64, InputError> {
    match v.parse::<f64>() {
        Ok(x) if x.is_finite() => Ok(x),
        _ => Err(InputError::new(
            source,
            at,
            format!("{what} must be a finite number (got '{v}')"),
        )),
    }
}

/// Writes the text format (shortest round-trip decimal for every double, so the state reads back
/// bit for bit up to the x = s_x + γ s_y conversion).
pub fn to_text(p: &Packing, comment: &str) -> String {
    let mut out = String::new();
    for line in comment.lines() {
        let _ = writeln!(out, "# {line}");
    }
    let _ = writeln!(out, "N {}\nL {}\ngamma {}", p.n(), p.box_l, p.strain);
    for (i, pos) in p.real_positions_wrapped().iter().enumerate() {
        let _ = writeln!(out, "{} {} {}", pos[0], pos[1], p.radius[i]);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_at_zero_strain_is_exact() {
        let p = Packing {
            box_l: 3.0,
            strain: 0.0,
            sx: vec![0.1, 1.2345678901234567, 2.9],
            sy: vec![0.3, 2.5, 1e-9],
            radius: vec![0.5, 0.7, 0.5],
        };
        let q = parse_text(&to_text(&p, "test"), "t").unwrap();
        assert_eq!(p, q);
    }

    #[test]
    fn errors_name_the_line() {
        let e = parse_text("N 2\nL 3\n0 0 0.5\n1 1\n", "f.txt").unwrap_err();
        assert_eq!(e.source, "f.txt");
        assert_eq!(e.key, "line 4");
        let e = parse_text("N 3\nL 3\n0 0 0.5\n1 1 0.5\n", "f.txt").unwrap_err();
        assert!(e.to_string().contains("says 3 particles"), "{e}");
        let e = parse_text("N 1\nL nan\n", "f.txt").unwrap_err();
        assert!(e.to_string().contains("L must be a finite number"), "{e}");
    }
}
