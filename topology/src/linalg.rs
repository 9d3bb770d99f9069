//! Small dense linear algebra for the agent dynamics (A is n×n with n a handful):
//! parsing matrices from the command line, eigenvalues that are exact on Jordan
//! blocks, spectral radii, M(A), controllability.

use crate::error::{Error, Result};
use nalgebra::{Complex, DMatrix, DVector};

/// Parses `"1.07,1;0,1"`: rows separated by `;`, entries by `,`.
pub fn parse_matrix(name: &str, text: &str) -> Result<DMatrix<f64>> {
    let bad = |why: String| Error::MatrixParse {
        name: name.to_string(),
        why,
    };
    let mut rows: Vec<Vec<f64>> = Vec::new();
    for (r, row) in text.split(';').enumerate() {
        let mut vals = Vec::new();
        for entry in row.split(',') {
            let e = entry.trim();
            let v: f64 = e
                .parse()
                .map_err(|_| bad(format!("row {r}: {e:?} is not a number")))?;
            if !v.is_finite() {
                return Err(Error::NotFinite(format!("{name} (row {r}, entry {e:?})")));
            }
            vals.push(v);
        }
        rows.push(vals);
    }
    from_rows(name, &rows)
}

/// Builds a matrix from rows, checking they are non-empty, equally long and finite.
pub fn from_rows(name: &str, rows: &[Vec<f64>]) -> Result<DMatrix<f64>> {
    let ncols = rows.first().map_or(0, Vec::len);
    if rows.is_empty() || ncols == 0 {
        return Err(Error::MatrixParse {
            name: name.to_string(),
            why: "it is empty".into(),
        });
    }
    if let Some((r, row)) = rows.iter().enumerate().find(|(_, r)| r.len() != ncols) {
        return Err(Error::MatrixParse {
            name: name.to_string(),
            why: format!("row {r} has {} entries, row 0 has {ncols}", row.len()),
        });
    }
    for (r, row) in rows.iter().enumerate() {
        if let Some(v) = row.iter().find(|v| !v.is_finite()) {
            return Err(Error::NotFinite(format!("{name} (row {r}, entry {v})")));
        }
    }
    Ok(DMatrix::from_fn(rows.len(), ncols, |i, j| rows[i][j]))
}

/// Formats a matrix back into the command-line syntax.
pub fn format_matrix(m: &DMatrix<f64>) -> String {
    (0..m.nrows())
        .map(|i| {
            (0..m.ncols())
                .map(|j| format!("{}", m[(i, j)]))
                .collect::<Vec<_>>()
                .join(",")
        })
        .collect::<Vec<_>>()
        .join(";")
}

/// Relative distance under which eigenvalues of a small matrix are taken to be one
/// defective cluster. A Jordan block of size m perturbed by round-off ε splits into
/// a ring of radius ≈ ε^(1/m) (1e-8 for m = 2, 6e-6 for m = 3) whose *mean* is still
/// accurate to ε; replacing each such cluster by its mean is what makes ρ of the
/// double integrator exactly 1 instead of 1 + 1e-8.
pub const EIGEN_CLUSTER_TOL: f64 = 1e-5;

/// Moduli above `1 + UNSTABLE_TOL` count as unstable in M(A).
pub const UNSTABLE_TOL: f64 = 1e-12;

/// Eigenvalues of a small real square matrix.
///
/// n = 1 and n = 2 use the closed form (a double root comes out exact); larger n
/// use nalgebra's real Schur form, with defective clusters replaced by their mean.
pub fn eigenvalues(m: &DMatrix<f64>) -> Vec<Complex<f64>> {
    let n = m.nrows();
    match n {
        0 => Vec::new(),
        1 => vec![Complex::new(m[(0, 0)], 0.0)],
        2 => {
            let t = m[(0, 0)] + m[(1, 1)];
            let c = m[(0, 0)] * m[(1, 1)] - m[(0, 1)] * m[(1, 0)];
            let h = 0.5 * t;
            // Discriminant as (a−d)²/4 + bc: no cancellation for a Jordan block.
            let half_diff = 0.5 * (m[(0, 0)] - m[(1, 1)]);
            let disc = half_diff * half_diff + m[(0, 1)] * m[(1, 0)];
            if disc >= 0.0 {
                let s = disc.sqrt();
                // Stable pair: the larger-modulus root directly, the other by c / r1.
                let r1 = if h >= 0.0 { h + s } else { h - s };
                let r2 = if r1 != 0.0 { c / r1 } else { h - s };
                vec![Complex::new(r1, 0.0), Complex::new(r2, 0.0)]
            } else {
                let s = (-disc).sqrt();
                vec![Complex::new(h, s), Complex::new(h, -s)]
            }
        }
        _ => {
            let raw: Vec<Complex<f64>> = m.clone().complex_eigenvalues().iter().copied().collect();
            cluster_means(&raw, m.norm().max(1.0))
        }
    }
}

fn cluster_means(vals: &[Complex<f64>], scale: f64) -> Vec<Complex<f64>> {
    let n = vals.len();
    // Union-find over "closer than the tolerance".
    let mut parent: Vec<usize> = (0..n).collect();
    fn root(p: &mut [usize], mut i: usize) -> usize {
        while p[i] != i {
            p[i] = p[p[i]];
            i = p[i];
        }
        i
    }
    for i in 0..n {
        for j in i + 1..n {
            if (vals[i] - vals[j]).norm() <= EIGEN_CLUSTER_TOL * scale {
                let (a, b) = (root(&mut parent, i), root(&mut parent, j));
                parent[a] = b;
            }
        }
    }
    let roots: Vec<usize> = (0..n).map(|i| root(&mut parent, i)).collect();
    roots
        .iter()
        .map(|&r| {
            let members: Vec<Complex<f64>> =
                (0..n).filter(|&j| roots[j] == r).map(|j| vals[j]).collect();
            members.iter().sum::<Complex<f64>>() / members.len() as f64
        })
        .collect()
}

/// Spectral radius max |λ|.
pub fn spectral_radius(m: &DMatrix<f64>) -> f64 {
    eigenvalues(m).iter().map(|z| z.norm()).fold(0.0, f64::max)
}

/// M(A) = Π |λ| over the eigenvalues with |λ| > 1 (1 when there are none).
pub fn unstable_product(a: &DMatrix<f64>) -> f64 {
    eigenvalues(a)
        .iter()
        .map(|z| z.norm())
        .filter(|&r| r > 1.0 + UNSTABLE_TOL)
        .product()
}

/// Whether every eigenvalue of `m` lies strictly inside the unit circle.
pub fn is_schur(m: &DMatrix<f64>) -> bool {
    spectral_radius(m) < 1.0
}

/// Checks the shapes of (A, B) and returns n: A n×n, B n×1.
pub fn check_dynamics(a: &DMatrix<f64>, b: &DMatrix<f64>) -> Result<usize> {
    let n = a.nrows();
    if a.ncols() != n {
        return Err(Error::Dimension(format!(
            "A must be square, it is {}×{}",
            a.nrows(),
            a.ncols()
        )));
    }
    if b.nrows() != n || b.ncols() != 1 {
        return Err(Error::Dimension(format!(
            "B must be {n}×1 for a {n}×{n} A (single input), it is {}×{}",
            b.nrows(),
            b.ncols()
        )));
    }
    for (name, m) in [("A", a), ("B", b)] {
        if m.iter().any(|v| !v.is_finite()) {
            return Err(Error::NotFinite(name.into()));
        }
    }
    Ok(n)
}

/// Checks K is 1×n and finite.
pub fn check_gain(k: &DMatrix<f64>, n: usize) -> Result<()> {
    if k.nrows() != 1 || k.ncols() != n {
        return Err(Error::Dimension(format!(
            "K must be 1×{n} for a {n}×{n} A, it is {}×{}",
            k.nrows(),
            k.ncols()
        )));
    }
    if let Some(v) = k.iter().find(|v| !v.is_finite()) {
        return Err(Error::NotFinite(format!("K (row 0, entry {v})")));
    }
    Ok(())
}

/// Checks (A, B) is controllable: the controllability matrix [B, AB, …] has full
/// rank, judged by its singular values relative to the largest.
pub fn check_controllable(a: &DMatrix<f64>, b: &DMatrix<f64>) -> Result<()> {
    let n = a.nrows();
    let mut c = DMatrix::zeros(n, n);
    let mut col: DVector<f64> = b.column(0).into_owned();
    for j in 0..n {
        c.set_column(j, &col);
        col = a * col;
    }
    let sv = c.singular_values();
    let max = sv.iter().copied().fold(0.0, f64::max);
    let rank = sv
        .iter()
        .filter(|&&s| s > 1e-10 * max.max(f64::MIN_POSITIVE))
        .count();
    if rank < n || max == 0.0 {
        return Err(Error::NotControllable {
            rank: if max == 0.0 { 0 } else { rank },
            n,
        });
    }
    Ok(())
}

/// The closed loop A − λ B K of one Laplacian mode.
pub fn mode_matrix(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    k: &DMatrix<f64>,
    lambda: f64,
) -> DMatrix<f64> {
    a - (b * k) * lambda
}

#[cfg(test)]
mod tests {
    use super::*;

    fn m(text: &str) -> DMatrix<f64> {
        parse_matrix("M", text).unwrap()
    }

    #[test]
    fn parse_and_errors() {
        let a = m("1.07,1;0,1");
        assert_eq!(a.shape(), (2, 2));
        assert_eq!(a[(0, 0)], 1.07);
        assert_eq!(format_matrix(&a), "1.07,1;0,1");
        assert!(
            parse_matrix("A", "1,2;3")
                .unwrap_err()
                .to_string()
                .contains("row 1 has 1")
        );
        assert!(
            parse_matrix("A", "1,x")
                .unwrap_err()
                .to_string()
                .contains("\"x\"")
        );
        assert!(matches!(
            parse_matrix("A", "1,NaN"),
            Err(Error::NotFinite(_))
        ));
        assert!(matches!(parse_matrix("A", "inf"), Err(Error::NotFinite(_))));
        assert!(parse_matrix("A", "").is_err());
    }

    #[test]
    fn jordan_blocks_are_exact() {
        assert_eq!(spectral_radius(&m("1,1;0,1")), 1.0);
        assert_eq!(unstable_product(&m("1,1;0,1")), 1.0);
        // Triple integrator: 3×3 Jordan block, generic solvers give 1 ± 1e-5.
        let j3 = m("1,1,0;0,1,1;0,0,1");
        assert!(
            (spectral_radius(&j3) - 1.0).abs() < 1e-14,
            "{}",
            spectral_radius(&j3)
        );
        assert_eq!(unstable_product(&j3), 1.0);
    }

    #[test]
    fn unstable_products() {
        assert!((unstable_product(&m("1.07,1;0,1")) - 1.07).abs() < 1e-15);
        assert_eq!(unstable_product(&m("0.5,0;0,0.2")), 1.0);
        // Complex pair of modulus 1.1: rotation scaled by 1.1 counts twice.
        let c = 1.1 * (0.3f64).cos();
        let s = 1.1 * (0.3f64).sin();
        let rot = m(&format!("{c},{s};{},{c}", -s));
        assert!((unstable_product(&rot) - 1.21).abs() < 1e-12);
        let a3 = m("2,0,0;0,-3,0;0,0,0.5");
        assert!((unstable_product(&a3) - 6.0).abs() < 1e-12);
    }

    #[test]
    fn dimension_and_controllability_checks() {
        let a = m("1,1;0,1");
        assert!(check_dynamics(&a, &m("0;1")).is_ok());
        assert!(check_dynamics(&a, &m("0;1;2")).is_err());
        assert!(check_dynamics(&m("1,2"), &m("0")).is_err());
        assert!(check_controllable(&a, &m("0;1")).is_ok());
        assert!(matches!(
            check_controllable(&a, &m("1;0")),
            Err(Error::NotControllable { rank: 1, n: 2 })
        ));
        assert!(check_gain(&m("1,2"), 2).is_ok());
        assert!(check_gain(&m("1;2"), 2).is_err());
    }
}
