//! The driving field and pattern (§7) against the reference: the exact chain white noise → grid →
//! interpolated field → c of packing_N64.json, and the statistics of our own generated fields
//! against field_grid_check.json.

#![allow(clippy::needless_range_loop)]

mod common;
use common::*;
use memsweep::drive::field::{grid_field, interpolate, spectrum, Pattern, WhiteNoise};
use memsweep::measure::moduli::{linear_response, pattern_variance, SolveOptions};
use memsweep::measure::structure::rattlers;
use memsweep::model::{ForceField, Potential};
use memsweep::rng::{stream, Stream};
use rand::{RngExt, SeedableRng};

/// The stored chain reproduced from the stored noise. The reference used numpy's FFT, we use
/// rustfft: the grids agree to rounding (≈1e-15 of the largest value; tolerance 1e-12).
#[test]
fn stored_noise_reproduces_grid_field_and_pattern() {
    for name in ["packing_N64.json", "packing_N256.json"] {
        let fix = load(name);
        let pat = &fix["pattern"];
        let m = pat["grid_M"].as_u64().unwrap() as usize;
        let l = f(&fix["L"]);
        let xi = f(&pat["xi"]);
        let noise = WhiteNoise {
            m,
            re: grid(&pat["white_noise_re"]),
            im: grid(&pat["white_noise_im"]),
        };
        let s = spectrum(m, l, xi);
        let s_ref = grid(&pat["spectrum_S"]);
        for k in 0..m * m {
            // exp of an argument rounded differently: a few ulps.
            assert!(
                (s[k] - s_ref[k]).abs() <= 1e-14 * s_ref[k].abs(),
                "S[{k}]: {} vs {}",
                s[k],
                s_ref[k]
            );
        }
        let (gx, gy) = grid_field(&noise, &s);
        let (rx, ry) = (grid(&pat["grid_field_x"]), grid(&pat["grid_field_y"]));
        let scale = rx.iter().chain(&ry).fold(0.0f64, |a, v| a.max(v.abs()));
        for k in 0..m * m {
            assert!(
                (gx[k] - rx[k]).abs() < 1e-12 * scale && (gy[k] - ry[k]).abs() < 1e-12 * scale,
                "{name} grid[{k}]"
            );
        }
        let p = packing(&fix, "positions", 0.0);
        let positions = p.real_positions_wrapped();
        let (fx, fy) = Pattern::raw_field(&gx, &gy, m, l, &positions);
        let (ix, iy) = cols(&pat["interpolated_field_raw"]);
        for i in 0..p.n() {
            assert!(
                (fx[i] - ix[i]).abs() < 1e-12 * scale && (fy[i] - iy[i]).abs() < 1e-12 * scale,
                "{name} field[{i}]"
            );
        }
        let mut ff = ForceField::new(Potential::Hertz, 0.3);
        let contacts = ff.contacts(&p);
        let r = rattlers(p.n(), &contacts);
        let c = Pattern::generate(&noise, l, xi, &positions, &r);
        let (cx, cy) = cols(&pat["c"]);
        for i in 0..p.n() {
            assert!(
                (c.cx[i] - cx[i]).abs() < 1e-12 && (c.cy[i] - cy[i]).abs() < 1e-12,
                "{name} c[{i}]"
            );
        }
        assert!((c.norm2() - 1.0).abs() < 1e-14);
        let keep: Vec<bool> = r.iter().map(|&b| !b).collect();
        let (mx, my) = c.mean(&keep);
        assert!(mx.abs() < 1e-15 && my.abs() < 1e-15);
        for i in 0..p.n() {
            if r[i] {
                assert_eq!(
                    (c.cx[i], c.cy[i]),
                    (0.0, 0.0),
                    "rattler {i} must not be driven"
                );
            }
        }
    }
}

/// ρ(r) = E[c(x)·c(x + r e_θ)] / E[|c(x)|²] of our generated raw fields (our RNG streams) at
/// every tabulated distance, for ξ = 2 and 5.5 on the N = 2048 box, within 3 standard errors
/// (delta method over realizations) of the exact expectation.
#[test]
fn generated_field_correlator_matches_expectation() {
    let fix = load("field_grid_check.json");
    let b = &fix["boxes"]["box_N2048"];
    let l = f(&b["L"]);
    let m = b["grid_M"].as_u64().unwrap() as usize;
    let rs = vec1(&b["r"]);
    let realizations = 1500;
    let points = 400;
    for entry in b["per_xi"].as_array().unwrap() {
        let xi = f(&entry["xi"]);
        if xi != 2.0 && xi != 5.5 {
            continue;
        }
        let exact = vec1(&entry["exact"]["interpolated_correlator_exact"]);
        let s = spectrum(m, l, xi);
        let mut num = vec![vec![0.0; realizations]; rs.len()];
        let mut den = vec![0.0; realizations];
        let mut pts = rand_chacha::ChaCha8Rng::seed_from_u64(99);
        for k in 0..realizations {
            let mut rng = stream(2024, k as u64, Stream::FieldNoise);
            let noise = WhiteNoise::draw(m, &mut rng);
            let (gx, gy) = grid_field(&noise, &s);
            for _ in 0..points {
                let (x, y) = (pts.random::<f64>() * l, pts.random::<f64>() * l);
                let (ax, ay) = (interpolate(&gx, m, l, x, y), interpolate(&gy, m, l, x, y));
                den[k] += ax * ax + ay * ay;
                let th = pts.random::<f64>() * 2.0 * std::f64::consts::PI;
                for (ri, &r) in rs.iter().enumerate() {
                    let (x2, y2) = (x + r * th.cos(), y + r * th.sin());
                    num[ri][k] +=
                        ax * interpolate(&gx, m, l, x2, y2) + ay * interpolate(&gy, m, l, x2, y2);
                }
            }
        }
        let dsum: f64 = den.iter().sum();
        let dbar = dsum / realizations as f64;
        for (ri, &r) in rs.iter().enumerate() {
            let est = num[ri].iter().sum::<f64>() / dsum;
            let var: f64 = (0..realizations)
                .map(|k| (num[ri][k] - est * den[k]).powi(2))
                .sum::<f64>()
                / ((realizations * (realizations - 1)) as f64 * dbar * dbar);
            let se = var.sqrt();
            let z = (est - exact[ri]) / se;
            assert!(
                z.abs() < 3.0,
                "ξ={xi} r={r}: ρ = {est:.5} ± {se:.5}, exact {:.5}, z = {z:.2}",
                exact[ri]
            );
        }
    }
}

/// The whole convention through to κ: the mean of 𝔉 and κ over our own realizations of c on the
/// N = 256 packing (ξ = 2) against the reference's 20000-realization means, within 4 combined
/// standard errors (the fixture README's rule for statistical targets).
#[test]
fn pattern_variance_and_kappa_means_match_reference() {
    let fix = load("field_grid_check.json");
    let entry = fix["packings"]
        .as_array()
        .unwrap()
        .iter()
        .find(|e| e["packing"].as_str() == Some("packing_N256.json") && f(&e["xi"]) == 2.0)
        .expect("N256 ξ=2 entry");
    let pk = load("packing_N256.json");
    let p = packing(&pk, "positions", 0.0);
    let mut ff = ForceField::new(Potential::Hertz, 0.3);
    let contacts = ff.contacts(&p);
    let r = rattlers(p.n(), &contacts);
    let positions = p.real_positions_wrapped();
    let m = entry["grid_M"].as_u64().unwrap() as usize;
    let realizations = 600;
    let (mut fs, mut ks) = (Vec::new(), Vec::new());
    for k in 0..realizations {
        let mut rng = stream(77, k as u64, Stream::FieldNoise);
        let noise = WhiteNoise::draw(m, &mut rng);
        let c = Pattern::generate(&noise, p.box_l, 2.0, &positions, &r);
        fs.push(pattern_variance(&contacts, &c.cx, &c.cy));
        let lr = linear_response(
            Potential::Hertz,
            &p,
            &contacts,
            Some((&c.cx, &c.cy)),
            SolveOptions {
                rtol: 1e-10,
                max_iterations: 100_000,
            },
        )
        .unwrap();
        ks.push(lr.kappa);
    }
    let stats = |v: &[f64]| {
        let n = v.len() as f64;
        let mean = v.iter().sum::<f64>() / n;
        let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0);
        (mean, (var / n).sqrt())
    };
    let (fm, fse) = stats(&fs);
    let (km, kse) = stats(&ks);
    let (ft, fts) = (f(&entry["F_mean"]), f(&entry["F_se"]));
    let (kt, kts) = (f(&entry["kappa_mean"]), f(&entry["kappa_se"]));
    assert!(
        (fm - ft).abs() < 4.0 * (fse * fse + fts * fts).sqrt(),
        "E[𝔉] = {fm} ± {fse}, reference {ft} ± {fts}"
    );
    assert!(
        (km - kt).abs() < 4.0 * (kse * kse + kts * kts).sqrt(),
        "E[κ] = {km} ± {kse}, reference {kt} ± {kts}"
    );
}
