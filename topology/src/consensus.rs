//! Consensusability (Assumption 1 of the paper): M(A) against δ(r).

use crate::error::{Error, Result};
use crate::linalg;
use nalgebra::DMatrix;

/// δ(r) = (1 + r)/(1 − r): the largest M(A) an eigenratio r tolerates. ∞ at r = 1.
pub fn delta(r: f64) -> f64 {
    if r >= 1.0 {
        f64::INFINITY
    } else {
        (1.0 + r) / (1.0 - r)
    }
}

/// Eq. (4): a consensus gain exists iff M(A) < δ(r).
pub fn consensusable(m: f64, delta: f64) -> bool {
    m < delta
}

/// Formats δ for messages and JSON: "inf" for ∞.
pub fn fmt_delta(d: f64) -> String {
    if d.is_infinite() {
        "inf".into()
    } else {
        format!("{d:.6}")
    }
}

/// Validated agent dynamics x(k+1) = A x(k) + B u(k) with single input.
#[derive(Debug, Clone, PartialEq)]
pub struct Dynamics {
    a: DMatrix<f64>,
    b: DMatrix<f64>,
}

impl Dynamics {
    /// Checks shapes (A n×n, B n×1), finiteness and controllability.
    pub fn new(a: DMatrix<f64>, b: DMatrix<f64>) -> Result<Self> {
        linalg::check_dynamics(&a, &b)?;
        linalg::check_controllable(&a, &b)?;
        Ok(Dynamics { a, b })
    }

    /// Parses A and B from the command-line syntax.
    pub fn parse(a: &str, b: &str) -> Result<Self> {
        Dynamics::new(linalg::parse_matrix("A", a)?, linalg::parse_matrix("B", b)?)
    }

    /// State dimension n.
    pub fn n(&self) -> usize {
        self.a.nrows()
    }

    /// A.
    pub fn a(&self) -> &DMatrix<f64> {
        &self.a
    }

    /// B.
    pub fn b(&self) -> &DMatrix<f64> {
        &self.b
    }

    /// M(A) = Π |λ_j^u(A)|.
    pub fn unstable_product(&self) -> f64 {
        linalg::unstable_product(&self.a)
    }

    /// Whether A itself is Schur (then ζ = 1 is admissible).
    pub fn a_is_schur(&self) -> bool {
        linalg::is_schur(&self.a)
    }

    /// Parses a gain K (1×n) for these dynamics.
    pub fn parse_gain(&self, text: &str) -> Result<DMatrix<f64>> {
        let k = linalg::parse_matrix("K", text)?;
        linalg::check_gain(&k, self.n())?;
        Ok(k)
    }

    /// Checks a gain K given as a vector.
    pub fn gain(&self, k: &[f64]) -> Result<DMatrix<f64>> {
        let k = DMatrix::from_row_slice(1, k.len(), k);
        linalg::check_gain(&k, self.n())?;
        Ok(k)
    }

    /// ρ(A − λ B K).
    pub fn mode_radius(&self, k: &DMatrix<f64>, lambda: f64) -> f64 {
        linalg::spectral_radius(&linalg::mode_matrix(&self.a, &self.b, k, lambda))
    }
}

/// Checks an error-free "a gain exists for this interval" and names both numbers otherwise.
pub fn require_consensusable(m: f64, delta_value: f64, what: &str) -> Result<()> {
    if consensusable(m, delta_value) {
        Ok(())
    } else {
        Err(Error::NotConsensusable {
            what: what.to_string(),
            m,
            delta: fmt_delta(delta_value),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn delta_values() {
        assert_eq!(delta(0.0), 1.0);
        assert_eq!(delta(1.0), f64::INFINITY);
        assert!((delta(1.0 / 8.0) - 9.0 / 7.0).abs() < 1e-15);
        assert_eq!(fmt_delta(f64::INFINITY), "inf");
    }

    #[test]
    fn dynamics_validation() {
        assert!(Dynamics::parse("1.07,1;0,1", "0;1").is_ok());
        assert!(matches!(
            Dynamics::parse("1.07,1;0,1", "0;1;1"),
            Err(Error::Dimension(_))
        ));
        assert!(matches!(
            Dynamics::parse("1,0;0,1", "0;1"),
            Err(Error::NotControllable { .. })
        ));
        let d = Dynamics::parse("1.07,1;0,1", "0;1").unwrap();
        assert!((d.unstable_product() - 1.07).abs() < 1e-15);
        assert!(d.parse_gain("1,2,3").is_err());
        assert!(d.parse_gain("1;2").is_err());
    }
}
