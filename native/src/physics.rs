//! The paper's energy model (eq. 3 with shelter) per edge, in the operation order of
//! `dronerange.physics.paper.PaperModel._per_kg` and `edge_energies`.
//!
//! The reference evaluates the formula as a chain of in-place numpy operations on whole
//! arrays (multiplications, additions, a square root and divisions: each correctly rounded);
//! this module performs the same operations on the same operands in the same order, one
//! edge at a time (no fused multiply-add), so both legs' energies are the reference's bits.

/// Per-edge inputs (the cached heading trig, the shelter, the length) and the scalars of one
/// configuration: `cos` and `sin` of the direction the wind blows toward, the wind speed,
/// the model's airspeed, `B_c` and `C_c`.
pub struct Wind<'a> {
    pub cos_h: &'a [f64],
    pub sin_h: &'a [f64],
    pub shelter: &'a [f64],
    pub length: &'a [f64],
    pub cos_toward: f64,
    pub sin_toward: f64,
    pub speed: f64,
    pub airspeed: f64,
    pub b: f64,
    pub c: f64,
}

/// The wind's part of eq. 3 at edge `i` (`_per_kg`: without `A_c D_c m` and `E_c`).
fn per_kg(w: &Wind, i: usize) -> f64 {
    let mut cos_d = w.cos_toward * w.cos_h[i];
    let mut tmp = w.sin_toward * w.sin_h[i];
    cos_d += tmp;
    let mut s_eff = 1.0 - w.shelter[i];
    s_eff *= w.speed;
    let mut along = s_eff * cos_d;
    along = w.airspeed - along;
    tmp = cos_d * cos_d;
    tmp = 1.0 - tmp;
    s_eff *= s_eff;
    s_eff *= tmp;
    let mut va2 = along * along;
    va2 += s_eff;
    tmp = va2.sqrt();
    along /= tmp; // cos(beta)
    va2 *= w.b;
    va2 += w.c;
    va2 *= w.length[i];
    va2 / along
}

/// Both legs' energies: `loaded_factor * wind + e` and `empty_factor * wind + e` per edge
/// (the factors are `A_c D_c (m0 + l)` and `A_c D_c (m0 + 0)`, computed by the caller).
pub fn energies(w: &Wind, loaded_factor: f64, empty_factor: f64, e: f64) -> (Vec<f64>, Vec<f64>) {
    let n = w.length.len();
    let (mut loaded, mut empty) = (Vec::with_capacity(n), Vec::with_capacity(n));
    for i in 0..n {
        let wind = per_kg(w, i);
        loaded.push(loaded_factor * wind + e);
        empty.push(empty_factor * wind + e);
    }
    (loaded, empty)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn calm_air_is_the_airspeed_term() {
        // No wind: va = V, cos(beta) = 1, so wind part = (V^2 B + C) L.
        let one = [1.0];
        let w = Wind {
            cos_h: &one,
            sin_h: &[0.0],
            shelter: &[0.0],
            length: &[100.0],
            cos_toward: 1.0,
            sin_toward: 0.0,
            speed: 0.0,
            airspeed: 10.0,
            b: 2.0,
            c: 5.0,
        };
        let (loaded, empty) = energies(&w, 3.0, 2.0, 7.0);
        assert_eq!((loaded[0], empty[0]), (3.0 * 20_500.0 + 7.0, 2.0 * 20_500.0 + 7.0));
    }

    #[test]
    fn a_headwind_costs_more_than_a_tailwind() {
        let w = |cos_toward: f64| Wind {
            cos_h: &[1.0],
            sin_h: &[0.0],
            shelter: &[0.5],
            length: &[100.0],
            cos_toward,
            sin_toward: 0.0,
            speed: 8.0,
            airspeed: 12.0,
            b: 1.0,
            c: 0.0,
        };
        let (tail, _) = energies(&w(1.0), 1.0, 1.0, 0.0);
        let (head, _) = energies(&w(-1.0), 1.0, 1.0, 0.0);
        // Felt wind 4 m/s: along 8 (tail) or 16 (head), cos(beta) 1: 64 x 100 vs 256 x 100.
        assert_eq!((tail[0], head[0]), (6400.0, 25_600.0));
    }
}
