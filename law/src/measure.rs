//! What a network's states say about consensus, as every observer of a run
//! reads it: the disagreement D = ‖e − 1⊗ē‖ and the mean ‖ē‖ of the formation
//! errors e_i = x_i − h_i. Summed in one fixed order (agents ascending, then
//! components), so the recorder's D(k) and the defender's are the same bits.

use crate::{MAX_DIM, State};

/// D = ‖e − 1⊗ē‖ and ‖ē‖ with e_i = x_i − h_i, over the first `dim` components.
pub fn disagreement(xs: &[State], offsets: &[State], dim: usize) -> (f64, f64) {
    let n = xs.len() as f64;
    let mut mean = [0.0f64; MAX_DIM];
    for (x, h) in xs.iter().zip(offsets) {
        for c in 0..dim {
            mean[c] += x[c] - h[c];
        }
    }
    for m in mean.iter_mut().take(dim) {
        *m /= n;
    }
    let mut d2 = 0.0;
    for (x, h) in xs.iter().zip(offsets) {
        for c in 0..dim {
            let e = x[c] - h[c] - mean[c];
            d2 += e * e;
        }
    }
    let m2: f64 = mean[..dim].iter().map(|v| v * v).sum();
    (d2.sqrt(), m2.sqrt())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn disagreement_of_a_formation() {
        let mut a = [0.0; MAX_DIM];
        let mut b = a;
        a[0] = 1.0;
        b[0] = 3.0;
        let (d, m) = disagreement(&[a, b], &[[0.0; MAX_DIM], [0.0; MAX_DIM]], 1);
        assert!((d - 2f64.sqrt()).abs() < 1e-15);
        assert_eq!(m, 2.0);
        let mut h = [0.0; MAX_DIM];
        h[0] = 2.0;
        let (d, _) = disagreement(&[a, b], &[[0.0; MAX_DIM], h], 1);
        assert_eq!(d, 0.0);
    }
}
