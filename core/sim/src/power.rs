//! The BMW i3 power model: a small MLP from (speed, acceleration) to electric power, with its
//! embedded weights.

use crate::PowerModelError;
use serde::Deserialize;

/// The embedded weights of the BMW i3 2014 power model (copied from the original environment).
const BMW_I3_JSON: &str = include_str!("../data/power_model_bmw_i3.json");

#[derive(Deserialize)]
struct Layer {
    #[serde(rename = "W")]
    w: Vec<Vec<f64>>,
    b: Vec<f64>,
}

#[derive(Deserialize)]
struct PowerJson {
    layers: Vec<Layer>,
}

/// Electric power (kW, positive = drawn from the battery) as a function of speed (m/s) and
/// acceleration (m/s²): an MLP 2 → 10 → 10 → 10 → 1 with ReLU hidden layers, fitted by the
/// original authors to dynamometer data.
#[derive(Debug, Clone, PartialEq)]
pub struct PowerModel {
    w0: [[f64; 10]; 2],
    b0: [f64; 10],
    w1: [[f64; 10]; 10],
    b1: [f64; 10],
    w2: [[f64; 10]; 10],
    b2: [f64; 10],
    w3: [f64; 10],
    b3: f64,
}

impl Default for PowerModel {
    fn default() -> Self {
        Self::bmw_i3()
    }
}

fn copy<const N: usize>(src: &[f64]) -> Option<[f64; N]> {
    src.try_into().ok()
}

fn rows<const R: usize, const C: usize>(src: &[Vec<f64>]) -> Option<[[f64; C]; R]> {
    let mut out = [[0.0; C]; R];
    if src.len() != R {
        return None;
    }
    for (o, s) in out.iter_mut().zip(src) {
        *o = copy::<C>(s)?;
    }
    Some(out)
}

impl PowerModel {
    /// The embedded BMW i3 2014 model.
    pub fn bmw_i3() -> Self {
        // The data file is part of the crate and checked by the tests.
        Self::from_json(BMW_I3_JSON).expect("embedded power model is valid")
    }

    /// Reads a model in the original's JSON layout (`layers: [{W: [n_in][n_out], b}]`).
    pub fn from_json(text: &str) -> Result<Self, PowerModelError> {
        let p: PowerJson = serde_json::from_str(text).map_err(PowerModelError::Json)?;
        let bad = || PowerModelError::Shape;
        if p.layers.len() != 4 {
            return Err(bad());
        }
        let l3: Vec<f64> = p.layers[3]
            .w
            .iter()
            .map(|r| r.first().copied().unwrap_or(f64::NAN))
            .collect();
        if p.layers[3].w.iter().any(|r| r.len() != 1) || p.layers[3].b.len() != 1 {
            return Err(bad());
        }
        Ok(PowerModel {
            w0: rows::<2, 10>(&p.layers[0].w).ok_or_else(bad)?,
            b0: copy::<10>(&p.layers[0].b).ok_or_else(bad)?,
            w1: rows::<10, 10>(&p.layers[1].w).ok_or_else(bad)?,
            b1: copy::<10>(&p.layers[1].b).ok_or_else(bad)?,
            w2: rows::<10, 10>(&p.layers[2].w).ok_or_else(bad)?,
            b2: copy::<10>(&p.layers[2].b).ok_or_else(bad)?,
            w3: copy::<10>(&l3).ok_or_else(bad)?,
            b3: p.layers[3].b[0],
        })
    }

    /// Power in kW at speed `v` (m/s) and acceleration `a` (m/s²). Not clipped.
    #[inline]
    pub fn power_kw(&self, v: f64, a: f64) -> f64 {
        let x = [v, a];
        let h0 = dense_relu(&x, &self.w0, &self.b0);
        let h1 = dense_relu(&h0, &self.w1, &self.b1);
        let h2 = dense_relu(&h1, &self.w2, &self.b2);
        let mut y = 0.0;
        for (h, w) in h2.iter().zip(&self.w3) {
            y += h * w;
        }
        y + self.b3
    }
}

#[inline(always)]
fn dense_relu<const I: usize>(x: &[f64; I], w: &[[f64; 10]; I], b: &[f64; 10]) -> [f64; 10] {
    let mut out = [0.0; 10];
    for (j, o) in out.iter_mut().enumerate() {
        let mut s = 0.0;
        for i in 0..I {
            s += x[i] * w[i][j];
        }
        *o = (s + b[j]).max(0.0);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_reference_check_points() {
        #[derive(Deserialize)]
        struct Checks {
            check_points_v_a_power: Vec<[f64; 3]>,
        }
        let c: Checks = serde_json::from_str(BMW_I3_JSON).unwrap();
        let m = PowerModel::bmw_i3();
        assert!(c.check_points_v_a_power.len() > 50);
        for [v, a, p] in c.check_points_v_a_power {
            let got = m.power_kw(v, a);
            assert!(
                (got - p).abs() <= 1e-9 * p.abs().max(1.0),
                "P({v},{a}) = {got}, want {p}"
            );
        }
        // Idle consumption stated by the spec.
        assert!((m.power_kw(0.0, 0.0) - 0.809).abs() < 1e-3);
    }

    #[test]
    fn rejects_wrong_shapes() {
        assert!(PowerModel::from_json(r#"{"layers": []}"#).is_err());
        assert!(PowerModel::from_json("not json").is_err());
    }
}
