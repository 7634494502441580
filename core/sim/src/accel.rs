//! The acceleration tables: an action in [−1, 1] to an acceleration at a speed, from the BMW
//! i3's power limits (docs/longicontrol-spec.md §2).

use crate::vehicle::*;

const GRID: usize = 38; // velocities 0, 1, …, 37 m/s

/// Acceleration that an electric power `p_kw` yields at speed `v` (> 0), as the original computes
/// it (operation order kept for bit-level agreement).
fn accel_from_power(v: f64, p_kw: f64) -> f64 {
    p_kw / (v * MASS) * 1000.0
        - (DRAG_COEFF * FRONTAL_AREA * AIR_DENSITY * (v * v) / (2.0 * MASS) + ROLLING_FRICTION * G)
}

/// The three lookup tables that map an action to an acceleration (docs/longicontrol-spec.md §2).
#[derive(Debug, Clone, PartialEq)]
pub struct AccelTables {
    /// Maximum acceleration (75 kW, capped at 3 m/s²), per 1 m/s grid point.
    pub a_max: [f64; GRID],
    /// Minimum acceleration (−50 kW, capped at −3 m/s²).
    pub a_min: [f64; GRID],
    /// Coasting acceleration (zero power: drag and rolling resistance).
    pub a_zero: [f64; GRID],
}

/// One table lookup at a speed: the accelerations an action is mapped between.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AccelRange {
    pub min: f64,
    pub zero: f64,
    pub max: f64,
}

impl Default for AccelTables {
    fn default() -> Self {
        Self::bmw_i3()
    }
}

impl AccelTables {
    /// The tables of the BMW i3 2014, built from the vehicle formula.
    pub fn bmw_i3() -> Self {
        let mut t = AccelTables {
            a_max: [0.0; GRID],
            a_min: [0.0; GRID],
            a_zero: [0.0; GRID],
        };
        // Hand-set standstill points of the original.
        t.a_max[0] = 1.0;
        for k in 1..GRID {
            let v = k as f64;
            t.a_max[k] = accel_from_power(v, POWER_LIMITS[1]).min(ACCEL_LIMITS[1]);
            t.a_min[k] = accel_from_power(v, POWER_LIMITS[0]).max(ACCEL_LIMITS[0]);
            t.a_zero[k] = accel_from_power(v, 0.0);
        }
        t
    }

    /// Piecewise-linear lookup at speed `v` with numpy `interp` semantics and the original's
    /// out-of-range values.
    #[inline]
    pub fn lookup(&self, v: f64) -> AccelRange {
        if v < 0.0 {
            return AccelRange {
                min: 0.0,
                zero: 0.0,
                max: 0.6258544444444445,
            };
        }
        if v > 37.0 || v.is_nan() {
            return AccelRange {
                min: -1e-6,
                zero: -1e-6,
                max: -1e-6,
            };
        }
        let j = v as usize; // floor, v in [0, 37]
        if j >= GRID - 1 {
            return AccelRange {
                min: self.a_min[GRID - 1],
                zero: self.a_zero[GRID - 1],
                max: self.a_max[GRID - 1],
            };
        }
        let dv = v - j as f64;
        let f = |tab: &[f64; GRID]| (tab[j + 1] - tab[j]) / 1.0 * dv + tab[j];
        AccelRange {
            min: f(&self.a_min),
            zero: f(&self.a_zero),
            max: f(&self.a_max),
        }
    }

    /// Maps an action (clipped to [−1, 1]) to an acceleration at speed `v`:
    /// `u = 0` coasts, `u > 0` interpolates towards `a_max`, `u < 0` towards `a_min`.
    #[inline]
    pub fn map(range: AccelRange, u: f64) -> f64 {
        let lim = if u > 0.0 { range.max } else { range.min };
        (lim - range.zero) * u.abs() + range.zero
    }
}
