//! Published coefficient sets. Each entry names its source; the tests measure every
//! method's order of convergence against the exact Kepler solution.

use super::Splitting;

/// The triple jump (Creutz & Gocksch 1989; Yoshida 1990, eq. 4.4): w₁ = 1/(2 − 2^{1/3}).
fn yoshida4() -> Splitting {
    let cbrt2 = 2f64.powf(1.0 / 3.0);
    let w1 = 1.0 / (2.0 - cbrt2);
    let w0 = -cbrt2 / (2.0 - cbrt2);
    Splitting::from_leapfrog_weights("yoshida4", 4, &[w1, w0, w1])
}

/// Symmetric weights w_k … w_1 w_0 w_1 … w_k from (w_1, …, w_k), w₀ = 1 − 2Σwᵢ.
fn symmetric(outer_to_inner: &[f64]) -> Vec<f64> {
    let w0 = 1.0 - 2.0 * outer_to_inner.iter().sum::<f64>();
    let mut w: Vec<f64> = outer_to_inner.to_vec();
    w.push(w0);
    w.extend(outer_to_inner.iter().rev());
    w
}

/// Yoshida 1990 (Phys. Lett. A 150, 262), Table 1, solution A: 7 stages, order 6.
/// Digits beyond the 15 the paper prints are the same solution carried to higher precision.
fn yoshida6() -> Splitting {
    let (w1, w2, w3) = (
        -1.177_679_984_178_871_006_946_415_680_964_315_73,
        0.235_573_213_359_358_133_684_793_182_978_534_602,
        0.784_513_610_477_557_263_819_497_633_866_349_876,
    );
    Splitting::from_leapfrog_weights("yoshida6", 6, &symmetric(&[w3, w2, w1]))
}

/// Yoshida 1990, Table 2, solution D: 15 stages, order 8.
fn yoshida8() -> Splitting {
    let w = [
        0.102_799_849_391_985,
        -1.960_610_232_975_49,
        1.938_139_137_622_76,
        -0.158_240_635_368_243,
        -1.444_852_236_860_48,
        0.253_693_336_566_229,
        0.914_844_246_229_740,
    ];
    let outer_to_inner: Vec<f64> = w.iter().rev().copied().collect();
    Splitting::from_leapfrog_weights("yoshida8", 8, &symmetric(&outer_to_inner))
}

/// Kahan & Li 1997 (Math. Comp. 66, 1089), s9odr6a: 9 stages, order 6.
fn kahan_li6() -> Splitting {
    let g = [
        0.392_161_444_007_314_139_279_250_56,
        0.332_599_136_789_359_438_599_748_64,
        -0.706_246_172_557_639_359_809_964_82,
        0.082_213_596_293_550_800_231_490_45,
    ];
    Splitting::from_leapfrog_weights("kahanli6", 6, &symmetric(&g))
}

/// Kahan & Li 1997, s17odr8a: 17 stages, order 8; far smaller error constants than
/// Yoshida's 15-stage solutions.
fn kahan_li8() -> Splitting {
    let g = [
        0.130_202_483_088_890_080_878_817_63,
        0.561_162_981_775_108_384_561_964_41,
        -0.389_474_962_644_847_286_408_078_60,
        0.158_841_906_555_155_600_896_210_75,
        -0.395_903_894_133_237_577_336_231_54,
        0.184_539_640_978_315_707_091_832_54,
        0.258_374_387_686_322_047_293_979_11,
        0.295_011_723_609_310_298_870_966_24,
    ];
    Splitting::from_leapfrog_weights("kahanli8", 8, &symmetric(&g))
}

/// McLachlan 1995 (SIAM J. Sci. Comput. 16, 151), s15odr8: 15 stages, order 8.
fn mclachlan8() -> Splitting {
    let g = [
        0.741_670_364_350_612_953_448_227_80,
        -0.409_100_825_800_031_593_997_300_10,
        0.190_754_710_296_238_379_953_876_26,
        -0.573_862_471_116_082_266_656_387_73,
        0.299_064_181_303_655_923_844_463_54,
        0.334_624_918_245_298_183_784_957_98,
        0.315_293_092_396_766_596_632_056_66,
    ];
    Splitting::from_leapfrog_weights("mclachlan8", 8, &symmetric(&g))
}

/// A symmetric kick-drift sequence from its published first half, as Blanes & Moan
/// print it. With one kick more than drifts, the middle stage is a kick (1 − 2Σkᵢ) and
/// the last drift before it closes its family (½ − Σdᵢ); with as many kicks as drifts,
/// the middle stage is a drift and the last kick closes the kicks.
fn symmetric_splitting(name: &'static str, order: u32, kicks: &[f64], drifts: &[f64]) -> Splitting {
    let mirror = |half: &[f64], middle: Option<f64>| -> Vec<f64> {
        let mut v = half.to_vec();
        v.extend(middle);
        v.extend(half.iter().rev());
        v
    };
    let closing = |half: &[f64]| -> Vec<f64> {
        let mut v = half.to_vec();
        v.push(0.5 - half.iter().sum::<f64>());
        v
    };
    let (kick_seq, drift_seq) = if kicks.len() == drifts.len() + 1 {
        let middle_kick = 1.0 - 2.0 * kicks.iter().sum::<f64>();
        (
            mirror(kicks, Some(middle_kick)),
            mirror(&closing(drifts), None),
        )
    } else {
        assert_eq!(
            kicks.len(),
            drifts.len(),
            "{name}: malformed coefficient table"
        );
        let middle_drift = 1.0 - 2.0 * drifts.iter().sum::<f64>();
        (
            mirror(&closing(kicks), None),
            mirror(drifts, Some(middle_drift)),
        )
    };
    Splitting {
        name,
        order,
        kicks: kick_seq,
        drifts: drift_seq,
    }
}

/// Blanes & Moan 2002 (J. Comput. Appl. Math. 142, 313), Table 3, SRKN₆ᵇ: a
/// Runge–Kutta–Nyström splitting (T quadratic in the momenta, as in every system here),
/// order 4 with 6 force evaluations.
fn blanes_moan4() -> Splitting {
    symmetric_splitting(
        "blanesmoan4",
        4,
        &[
            0.082_984_406_417_405_2,
            0.396_309_801_498_368,
            -0.039_056_304_922_348_6,
        ],
        &[0.245_298_957_184_271, 0.604_872_665_711_080],
    )
}

/// Blanes & Moan 2002, Table 3, SRKN₁₁ᵇ: order 6 with 11 force evaluations.
fn blanes_moan6() -> Splitting {
    symmetric_splitting(
        "blanesmoan6",
        6,
        &[
            0.041_464_998_518_262_4,
            0.198_128_671_918_067,
            -0.040_006_192_104_153_3,
            0.075_253_984_301_580_7,
            -0.011_511_387_420_687_9,
        ],
        &[
            0.123_229_775_946_271,
            0.290_553_797_799_558,
            -0.127_049_212_625_417,
            -0.246_331_761_062_075,
            0.357_208_872_795_928,
        ],
    )
}

/// All splittings, in the order the method list shows them.
pub fn splittings() -> Vec<Splitting> {
    vec![
        Splitting::from_leapfrog_weights("leapfrog", 2, &[1.0]),
        yoshida4(),
        yoshida6(),
        yoshida8(),
        blanes_moan4(),
        blanes_moan6(),
        kahan_li6(),
        kahan_li8(),
        mclachlan8(),
    ]
}

/// Splittings of H = H_Kepler + H_perturbation (`systems::kepler_wh`), whose drift is the
/// exact Kepler flow; their order is in the perturbation. "kepler" is the drift alone
/// (no kick: exact for the Newtonian problem, whose perturbation is zero), "wh" the
/// kick-drift-kick map of Wisdom & Holman 1991, "wh4" and "wh6" Yoshida's compositions
/// of it, with the weights of "yoshida4" and "yoshida6".
pub fn kepler_splittings() -> Vec<Splitting> {
    vec![
        Splitting {
            name: "kepler",
            order: super::EXACT,
            kicks: vec![0.0, 0.0],
            drifts: vec![1.0],
        },
        Splitting::from_leapfrog_weights("wh", 2, &[1.0]),
        Splitting {
            name: "wh4",
            ..yoshida4()
        },
        Splitting {
            name: "wh6",
            ..yoshida6()
        },
    ]
}

/// Splittings of the logarithmic Hamiltonian (`systems::kepler_logh`): its two sub-flows
/// are exact, so the leapfrog and its compositions apply as they are.
pub fn logh_splittings() -> Vec<Splitting> {
    vec![
        Splitting::from_leapfrog_weights("logh", 2, &[1.0]),
        Splitting {
            name: "logh4",
            ..yoshida4()
        },
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_splitting_is_consistent_and_symmetric() {
        for s in splittings() {
            assert_eq!(s.kicks.len(), s.drifts.len() + 1, "{}", s.name);
            let a: f64 = s.kicks.iter().sum();
            let b: f64 = s.drifts.iter().sum();
            assert!(
                (a - 1.0).abs() < 1e-14 && (b - 1.0).abs() < 1e-14,
                "{}",
                s.name
            );
            let k = &s.kicks;
            let d = &s.drifts;
            assert!(
                k.iter().zip(k.iter().rev()).all(|(x, y)| x == y),
                "{}",
                s.name
            );
            assert!(
                d.iter().zip(d.iter().rev()).all(|(x, y)| x == y),
                "{}",
                s.name
            );
        }
    }

    #[test]
    fn the_kepler_and_logh_splittings_are_consistent_and_symmetric() {
        for s in kepler_splittings().into_iter().chain(logh_splittings()) {
            let kicks: f64 = s.kicks.iter().sum();
            let drifts: f64 = s.drifts.iter().sum();
            // "kepler" drifts alone; every other one kicks with total weight 1.
            let expected_kicks = if s.name == "kepler" { 0.0 } else { 1.0 };
            assert_eq!(s.kicks.len(), s.drifts.len() + 1, "{}", s.name);
            assert!(
                (kicks - expected_kicks).abs() < 1e-14 && (drifts - 1.0).abs() < 1e-14,
                "{}",
                s.name
            );
            assert!(s.kicks.iter().eq(s.kicks.iter().rev()), "{}", s.name);
            assert!(s.drifts.iter().eq(s.drifts.iter().rev()), "{}", s.name);
        }
    }
}
