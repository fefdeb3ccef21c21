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

/// All splittings, in the order the method list shows them.
pub fn splittings() -> Vec<Splitting> {
    vec![
        Splitting::from_leapfrog_weights("leapfrog", 2, &[1.0]),
        yoshida4(),
        yoshida6(),
        yoshida8(),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_splitting_is_consistent_and_symmetric() {
        for s in splittings() {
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
}
