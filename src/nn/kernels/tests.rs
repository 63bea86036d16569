//! Each kernel path this CPU has, against an FMA chain (bits) and a naive f64 product.

use super::paths::{available, on_each, with_kernels};
use super::*;
use crate::rng::Rng;
use ndarray::Array2;

#[test]
fn the_test_switch_picks_the_path() {
    let w = Array2::<f32>::zeros((3, 5));
    let mut seen = Vec::new();
    on_each(|path| {
        let packed = with_packed(w.view(), Layout::AsIs, |p| p.panels.is_some());
        assert_eq!(packed, path != Kernels::Portable, "{path:?}");
        seen.push(path);
    });
    assert_eq!(seen, available());
    assert_eq!(seen.last(), Some(&Kernels::Portable));
    // The switch is restored after a forced section, also after a panic in it.
    let before = kernels();
    let caught = std::panic::catch_unwind(|| with_kernels(Kernels::Portable, || panic!("inside")));
    assert!(caught.is_err());
    assert_eq!(kernels(), before);
}

/// The hand-blocked kernels' contract: every element is its init, then one fused
/// multiply-add per k in increasing k, then the epilogue. Computed here one element at
/// a time with `f32::mul_add`, it must agree to the bit, which is what makes the
/// AVX-512 and AVX2 machines produce the same datasets and models.
fn fma_chain(
    a: &Array2<f32>,
    b: &Array2<f32>,
    start: &Array2<f32>,
    init: Init,
    epilogue: Epilogue,
) -> Array2<f32> {
    Array2::from_shape_fn((a.nrows(), b.ncols()), |(r, j)| {
        let mut v = match init {
            Init::Zero => 0.0,
            Init::Bias(bias) => bias[j],
            Init::Accumulate => start[[r, j]],
        };
        for kk in 0..a.ncols() {
            v = a[[r, kk]].mul_add(b[[kk, j]], v);
        }
        match epilogue {
            Epilogue::None => v,
            Epilogue::Relu => v.max(0.0),
            Epilogue::ReluMask(act) => {
                if act[[r, j]] > 0.0 {
                    v
                } else {
                    0.0
                }
            }
        }
    })
}

#[test]
fn hand_blocked_kernels_give_the_bits_of_an_fma_chain() {
    on_each(|path| {
        if path == Kernels::Portable {
            return;
        }
        let mut rng = Rng::new(75);
        for &(m, k, n) in &[
            (1, 1, 1),
            (7, 3, 5),
            (13, 21, 64),
            (25, 64, 70),
            (50, 23, 128),
            (19, 128, 1),
            (30, 64, 192),
            (6, 5, 200),
            (11, 37, 17),
        ] {
            let a = random(m, k, &mut rng);
            let b = random(k, n, &mut rng);
            let bias: Vec<f32> = (0..n).map(|_| rng.uniform_f32(-1.0, 1.0)).collect();
            let start = random(m, n, &mut rng);
            let act = random(m, n, &mut rng);
            for (init, epilogue) in [
                (Init::Zero, Epilogue::None),
                (Init::Bias(&bias), Epilogue::Relu),
                (Init::Accumulate, Epilogue::ReluMask(act.view())),
            ] {
                let mut c = start.clone();
                with_packed(b.view(), Layout::AsIs, |p| {
                    matmul(a.view(), p, c.view_mut(), init, epilogue)
                });
                let expected = fma_chain(&a, &b, &start, init, epilogue);
                assert_eq!(c, expected, "{path:?} {m}x{k}x{n}");
            }
        }
        // Weight gradients reduce over rows in row order, across the 512-row blocks.
        for &(m, o, i) in &[(700, 5, 21), (1030, 13, 23), (33, 192, 64), (3, 1, 128)] {
            let a = random(m, o, &mut rng);
            let b = random(m, i, &mut rng);
            let start = random(o, i, &mut rng);
            let mut c = start.clone();
            matmul_at_b(a.view(), b.view(), c.view_mut(), None);
            let expected = fma_chain(
                &a.t().to_owned(),
                &b,
                &start,
                Init::Accumulate,
                Epilogue::None,
            );
            assert_eq!(c, expected, "{path:?} at_b {m}x{o}x{i}");
        }
    });
}

fn random(rows: usize, cols: usize, rng: &mut Rng) -> Array2<f32> {
    Array2::from_shape_simple_fn((rows, cols), || rng.uniform_f32(-1.0, 1.0))
}

fn naive(a: &Array2<f32>, b: &Array2<f32>) -> Array2<f64> {
    Array2::from_shape_fn((a.nrows(), b.ncols()), |(i, j)| {
        (0..a.ncols())
            .map(|k| a[[i, k]] as f64 * b[[k, j]] as f64)
            .sum()
    })
}

fn close(x: &Array2<f32>, y: &Array2<f64>) -> bool {
    x.iter()
        .zip(y.iter())
        .all(|(&x, &y)| (x as f64 - y).abs() <= 1e-5 * (1.0 + y.abs()))
}

#[test]
fn matmul_modes_match_a_naive_product() {
    on_each(|_path| {
        let mut rng = Rng::new(71);
        for &(m, k, n) in &[
            (1, 1, 1),
            (7, 3, 5),
            (13, 21, 64),
            (25, 64, 70),
            (50, 23, 128),
            (19, 128, 1),
            (30, 64, 192),
            (6, 5, 200),
        ] {
            let a = random(m, k, &mut rng);
            let b = random(k, n, &mut rng);
            let bias: Vec<f32> = (0..n).map(|_| rng.uniform_f32(-1.0, 1.0)).collect();
            let start = random(m, n, &mut rng);
            let act = random(m, n, &mut rng);
            let product = naive(&a, &b);
            for fast in [true, false] {
                let run = |init: Init, epilogue: Epilogue| {
                    let mut c = start.clone();
                    if fast {
                        // Packed from b and from bᵀ must agree.
                        let bt = b.t().to_owned();
                        let mut c2 = start.clone();
                        with_packed(b.view(), Layout::AsIs, |p| {
                            matmul(a.view(), p, c.view_mut(), init, epilogue)
                        });
                        with_packed(bt.view(), Layout::Transposed, |p| {
                            matmul(a.view(), p, c2.view_mut(), init, epilogue)
                        });
                        assert_eq!(c, c2);
                    } else {
                        matmul_portable(a.view(), b.view(), c.view_mut(), init, epilogue);
                    }
                    c
                };
                assert!(
                    close(&run(Init::Zero, Epilogue::None), &product),
                    "{m}x{k}x{n}"
                );
                let with_bias =
                    &product + &ndarray::Array1::from_iter(bias.iter().map(|&v| v as f64));
                assert!(close(&run(Init::Bias(&bias), Epilogue::None), &with_bias));
                assert!(close(
                    &run(Init::Bias(&bias), Epilogue::Relu),
                    &with_bias.mapv(|v| v.max(0.0))
                ));
                let accumulated = &product + &start.mapv(|v| v as f64);
                let masked = Array2::from_shape_fn((m, n), |(i, j)| {
                    if act[[i, j]] > 0.0 {
                        accumulated[[i, j]]
                    } else {
                        0.0
                    }
                });
                assert!(close(
                    &run(Init::Accumulate, Epilogue::ReluMask(act.view())),
                    &masked
                ));
            }
        }
    });
}

#[test]
fn weight_gradient_product_matches_a_naive_one() {
    on_each(|_path| {
        let mut rng = Rng::new(72);
        for &(m, o, i) in &[(700, 5, 21), (1030, 128, 23), (33, 192, 64), (3, 1, 128)] {
            let a = random(m, o, &mut rng);
            let b = random(m, i, &mut rng);
            let start = random(o, i, &mut rng);
            let expected = naive(&a.t().to_owned(), &b) + start.mapv(|v| v as f64);
            let mut c = start.clone();
            let mut sums = vec![1.0; o];
            matmul_at_b(a.view(), b.view(), c.view_mut(), Some(&mut sums));
            let worst = c
                .iter()
                .zip(expected.iter())
                .map(|(&x, &y)| (x as f64 - y).abs())
                .fold(0.0, f64::max);
            // f32 sums of m terms: allow rounding that grows with m (a bug gives O(1) errors).
            assert!(worst < 1e-7 * m as f64 + 1e-5, "{m}x{o}x{i}: worst {worst}");
            for (j, s) in sums.iter().enumerate() {
                let direct: f64 = 1.0 + a.column(j).iter().map(|&v| v as f64).sum::<f64>();
                assert!((*s as f64 - direct).abs() < 1e-4, "{s} vs {direct}");
            }
        }
    });
}

#[test]
fn strided_operands_agree_with_contiguous_ones() {
    on_each(|_path| {
        // A column-major input (e.g. a transposed view) cannot use the row kernels and
        // must give the same result through the fallback.
        let mut rng = Rng::new(74);
        let a_t = random(21, 37, &mut rng);
        let a = a_t.t();
        let b = random(21, 70, &mut rng);
        let mut strided = Array2::zeros((37, 70));
        let mut contiguous = Array2::zeros((37, 70));
        with_packed(b.view(), Layout::AsIs, |p| {
            matmul(a, p, strided.view_mut(), Init::Zero, Epilogue::Relu);
            matmul(
                a.as_standard_layout().view(),
                p,
                contiguous.view_mut(),
                Init::Zero,
                Epilogue::Relu,
            );
        });
        assert!(close(
            &strided,
            &naive(&a.to_owned(), &b).mapv(|v| v.max(0.0))
        ));
        assert!(close(
            &contiguous,
            &naive(&a.to_owned(), &b).mapv(|v| v.max(0.0))
        ));
    });
}

#[test]
fn packed_operands_nest() {
    on_each(|_path| {
        let mut rng = Rng::new(73);
        let (w1, w2) = (random(5, 3, &mut rng), random(40, 70, &mut rng));
        let x = random(4, 5, &mut rng);
        let y = random(4, 70, &mut rng);
        with_packed(w1.view(), Layout::AsIs, |p1| {
            with_packed(w2.view(), Layout::Transposed, |p2| {
                let mut c1 = Array2::zeros((4, 3));
                let mut c2 = Array2::zeros((4, 40));
                matmul(x.view(), p1, c1.view_mut(), Init::Zero, Epilogue::None);
                matmul(y.view(), p2, c2.view_mut(), Init::Zero, Epilogue::None);
                assert!(close(&c1, &naive(&x, &w1)));
                assert!(close(&c2, &naive(&y, &w2.t().to_owned())));
            })
        });
    });
}
#[test]
fn packed_sets_hold_any_number_of_layers() {
    // More layers than the inline arrays hold (a 12-layer MLP): every one is packed
    // as with_packed packs it alone, spilled or not, and a second set of the same
    // shapes reuses the returned buffers.
    on_each(|_path| {
        let mut rng = Rng::new(74);
        let weights: Vec<Array2<f32>> = (0..INLINE_PACKED + 4)
            .map(|i| random(3 + i, 20 - i, &mut rng))
            .collect();
        for _ in 0..2 {
            let set = PackedSet::new(weights.iter().map(|w| w.view()), Layout::Transposed);
            for (i, w) in weights.iter().enumerate() {
                let x = random(5, w.ncols(), &mut rng);
                let mut via_set = Array2::zeros((5, w.nrows()));
                let mut alone = Array2::zeros((5, w.nrows()));
                matmul(
                    x.view(),
                    &set.get(i),
                    via_set.view_mut(),
                    Init::Zero,
                    Epilogue::None,
                );
                with_packed(w.view(), Layout::Transposed, |p| {
                    assert_eq!(set.get(i).panels, p.panels, "layer {i}");
                    matmul(x.view(), p, alone.view_mut(), Init::Zero, Epilogue::None);
                });
                assert_eq!(via_set, alone, "layer {i}");
                assert!(close(&via_set, &naive(&x, &w.t().to_owned())), "layer {i}");
            }
        }
    });
}
