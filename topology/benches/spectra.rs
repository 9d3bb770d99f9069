//! Speed figures for the spectral paths (run: `cargo bench -p topology`).
//!
//! Prints wall times; it asserts nothing, because shared 2-core machines are noisy.
//! Set `BENCH_DENSE=1` to include nalgebra's dense decomposition at N = 2,000
//! (about 10 s) for comparison, and `BENCH_BIG_N` to change the large case.

use std::time::Instant;
use topology::generate::{self, RegularMethod};
use topology::spectrum::{self, Method, laplacian_operator};
use topology::{GroundSet, lanczos};

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn time<T>(f: impl FnOnce() -> T) -> (T, f64) {
    let t = Instant::now();
    let r = f();
    (r, t.elapsed().as_secs_f64())
}

fn main() {
    // `cargo bench` passes `--bench`; anything else (e.g. a filter) is ignored.
    println!(
        "topology spectra bench ({} cores)",
        std::thread::available_parallelism().map_or(0, |n| n.get())
    );

    // N = 2,000, d = 4: what `topology analyze --ground 0` computes.
    let (g, t_gen) =
        time(|| generate::random_regular(2000, 4, 1, RegularMethod::Auto).expect("graph"));
    println!(
        "N=2000 d=4   generate                         {:>9.4} s",
        t_gen
    );
    let s0 = GroundSet::new(2000, &[0]).expect("set");
    let mut runs = Vec::new();
    let mut last = None;
    for _ in 0..7 {
        let ((l, gs), t) = time(|| {
            let l = spectrum::laplacian_spectrum(&g, Method::Sparse, false).expect("L");
            let gs = spectrum::grounded_spectrum(&g, &s0, Method::Sparse, false).expect("Lbar");
            (l, gs)
        });
        runs.push(t);
        last = Some((l, gs));
    }
    let (l, gs) = last.expect("ran");
    println!(
        "N=2000 d=4   λ2, λN, λ̄1, λ̄max (Lanczos)       {:>9.4} s median of 7   (λ2 = {:.9}, λ̄1 = {:.9})",
        median(runs),
        l.lo,
        gs.lo
    );
    if std::env::var_os("BENCH_DENSE").is_some() {
        let (e, t) = time(|| spectrum::sorted_eigenvalues(spectrum::laplacian(&g)));
        println!(
            "N=2000 d=4   all eigenvalues (nalgebra dense) {:>9.4} s   |Δλ2| = {:.2e}",
            t,
            (e[1] - l.lo).abs()
        );
    }

    // N = 100,000, d = 6: the extreme eigenvalues only.
    let big: usize = std::env::var("BENCH_BIG_N")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(100_000);
    let (g, t_gen) =
        time(|| generate::random_regular(big, 6, 1, RegularMethod::Auto).expect("graph"));
    println!(
        "N={big} d=6 generate (Steger–Wormald)        {:>9.4} s",
        t_gen
    );
    let (op, t_build) = time(|| laplacian_operator(&g, &GroundSet::default()));
    let (x, t_l) = time(|| lanczos::extremes(&op, true, lanczos::DEFAULT_TOL).expect("L"));
    let s0 = GroundSet::new(big, &[0]).expect("set");
    let (opg, t_build_g) = time(|| laplacian_operator(&g, &s0));
    let (y, t_g) = time(|| lanczos::extremes(&opg, false, lanczos::DEFAULT_TOL).expect("Lbar"));
    println!(
        "N={big} d=6 build sparse L and L̄             {:>9.4} s",
        t_build + t_build_g
    );
    println!(
        "N={big} d=6 λ2, λN (Lanczos, 1 deflated)      {:>9.4} s   {} steps, λ2 = {:.9}, λN = {:.9}",
        t_l, x.iterations, x.min, x.max
    );
    println!(
        "N={big} d=6 λ̄1, λ̄max (Lanczos)              {:>9.4} s   {} steps, λ̄1 = {:.6e}, λ̄max = {:.9}",
        t_g, y.iterations, y.min, y.max
    );
    println!(
        "N={big} d=6 extremes total (excl. generate)   {:>9.4} s",
        t_build + t_build_g + t_l + t_g
    );
    // Self-consistency where no dense reference is affordable: a 100× tighter
    // tolerance must move the answers by less than the 1e-9 the tests demand.
    let (xt, t_t) =
        time(|| lanczos::extremes(&op, true, lanczos::DEFAULT_TOL / 100.0).expect("L tight"));
    println!(
        "N={big} d=6 λ2, λN at tol/100                 {:>9.4} s   {} steps, |Δλ2| = {:.1e}, |ΔλN| = {:.1e}",
        t_t,
        xt.iterations,
        (xt.min - x.min).abs(),
        (xt.max - x.max).abs()
    );
}
