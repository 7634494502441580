//! Tracks: speed-limit signs along the route, the presets, random tracks from the original's
//! MT19937 stream, and JSON track files.

use crate::{TrackError, TrackFileError, TrackSourceError, SENSOR_RANGE};
use serde_json::Value;

/// The lowest speed limit a track may set: 1 km/h (m/s). Below it a limit is not a road's.
pub const MIN_LIMIT_M_S: f64 = 1.0 / 3.6;
/// The highest speed limit a track may set: 250 km/h (m/s).
pub const MAX_LIMIT_M_S: f64 = 250.0 / 3.6;
/// The farthest a sign may stand: 10,000 km (m).
pub const MAX_POSITION_M: f64 = 1e7;

/// A route: speed-limit signs at positions (m), each valid until the next one.
///
/// Internally the original's `−∞` sentinel is kept at index 0 (with the first limit), so the
/// sensor can follow the original's index arithmetic exactly.
#[derive(Debug, Clone, PartialEq)]
pub struct Track {
    pos: Vec<f64>,
    lim: Vec<f64>,
}

/// What the preview sensor reports at a position (docs/longicontrol-spec.md §5).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorReading {
    /// Limit in force at the position (m/s).
    pub current_limit: f64,
    /// Next two limits (m/s); repeated when fewer signs are in range.
    pub future_limits: [f64; 2],
    /// Distances to them (m); `SENSOR_RANGE` when nothing is in range.
    pub future_distances: [f64; 2],
}

/// The speed-limit preview sensor.
pub trait Sensor {
    fn sense(&self, x: f64) -> SensorReading;
}

impl Track {
    /// A track from signs `(position m, limit m/s)`. Positions must be finite and strictly
    /// increasing with the first at 0 m; limits finite and positive.
    pub fn new(positions_m: Vec<f64>, limits_m_s: Vec<f64>) -> Result<Self, TrackError> {
        let invalid = |message: String| TrackError::Invalid {
            line: None,
            message,
        };
        validate(&positions_m, &limits_m_s).map_err(|(_, m)| invalid(m))?;
        Ok(Self::from_validated(positions_m, limits_m_s))
    }

    /// The speed limits of the signs (m/s), in order.
    pub fn limits_m_s(&self) -> &[f64] {
        &self.lim[1..]
    }

    fn from_validated(positions_m: Vec<f64>, limits_m_s: Vec<f64>) -> Self {
        let mut pos = Vec::with_capacity(positions_m.len() + 1);
        pos.push(f64::NEG_INFINITY);
        pos.extend(positions_m);
        let mut lim = Vec::with_capacity(limits_m_s.len() + 1);
        lim.push(limits_m_s[0]);
        lim.extend(limits_m_s);
        Track { pos, lim }
    }

    /// A track as the original `DeterministicTrack(speed_limit_positions=km, speed_limits=km/h)`
    /// builds it, including its float32 rounding: position = `km as f32 * 1000`,
    /// limit = `kmh as f32 / 3.6`.
    pub fn deterministic(positions_m: &[f64], limits_kmh: &[f64]) -> Result<Self, TrackError> {
        let pos = positions_m
            .iter()
            .map(|&m| ((m / 1000.0) as f32 * 1000f32) as f64)
            .collect();
        let lim = limits_kmh
            .iter()
            .map(|&k| (k as f32 / 3.6f32) as f64)
            .collect();
        Self::new(pos, lim)
    }

    /// A named layout, both with signs at 0/250/500/750 m:
    /// `original` (50/80/40/50 km/h, the environment's default) and `paper`
    /// (50/120/40/50 km/h, the paper's test drive).
    pub fn preset(name: &str) -> Result<Self, TrackError> {
        name.parse::<Preset>()?.track()
    }

    /// A track drawn by the random generator (positions m, limits km/h): limits are stored as
    /// `kmh / 3.6` in f64, as the original's stochastic track does.
    pub fn from_drawn(positions_m: Vec<f64>, limits_kmh: &[u32]) -> Self {
        let lim = limits_kmh.iter().map(|&k| k as f64 / 3.6).collect();
        Self::from_validated(positions_m, lim)
    }

    /// Parses the reference `*_track.json` format: `speed_limit_positions_m` (a leading `null`
    /// is the −∞ sentinel and is dropped together with its limit) and `speed_limits_m_s`
    /// (or `speed_limits_km_h`). Errors name the line of the offending value.
    pub fn from_json_str(text: &str) -> Result<Self, TrackError> {
        let v: Value = serde_json::from_str(text).map_err(|e| TrackError::Parse {
            line: e.line(),
            message: e.to_string(),
        })?;
        let parse_err = |message: String| TrackError::Parse { line: 1, message };
        let obj = v
            .as_object()
            .ok_or_else(|| parse_err("a track file must hold a JSON object".into()))?;
        let (lim_key, scale) = if obj.contains_key("speed_limits_m_s") {
            ("speed_limits_m_s", 1.0)
        } else if obj.contains_key("speed_limits_km_h") {
            ("speed_limits_km_h", 1.0 / 3.6)
        } else {
            return Err(parse_err(
                "missing key 'speed_limits_m_s' (or 'speed_limits_km_h')".into(),
            ));
        };
        let pos_key = "speed_limit_positions_m";
        let numbers = |key: &str| -> Result<Vec<Option<f64>>, TrackError> {
            let arr = obj
                .get(key)
                .ok_or_else(|| parse_err(format!("missing key '{key}'")))?
                .as_array()
                .ok_or_else(|| parse_err(format!("'{key}' must be an array")))?;
            arr.iter()
                .enumerate()
                .map(|(i, x)| match x {
                    Value::Null => Ok(None),
                    Value::Number(n) => Ok(n.as_f64()),
                    _ => Err(TrackError::Invalid {
                        line: element_line(text, key, i),
                        message: format!("{key}[{i}] is not a number"),
                    }),
                })
                .collect()
        };
        let mut pos = numbers(pos_key)?;
        let mut lim = numbers(lim_key)?;
        let mut offset = 0;
        if pos.first() == Some(&None) {
            pos.remove(0);
            if !lim.is_empty() {
                lim.remove(0);
            }
            offset = 1;
        }
        let located = |key: &str, i: usize, message: String| TrackError::Invalid {
            line: element_line(text, key, i + offset),
            message,
        };
        let pos: Vec<f64> = pos
            .into_iter()
            .enumerate()
            .map(|(i, p)| {
                p.ok_or_else(|| located(pos_key, i, format!("{pos_key}[{}] is null", i + offset)))
            })
            .collect::<Result<_, _>>()?;
        let lim: Vec<f64> = lim
            .into_iter()
            .enumerate()
            .map(|(i, l)| {
                l.map(|l| l * scale).ok_or_else(|| {
                    located(lim_key, i, format!("{lim_key}[{}] is null", i + offset))
                })
            })
            .collect::<Result<_, _>>()?;
        validate(&pos, &lim).map_err(|(which, message)| match which {
            Some((true, i)) => located(pos_key, i, message),
            Some((false, i)) => located(lim_key, i, message),
            None => TrackError::Invalid {
                line: element_line(text, pos_key, 0).map(|l| l.saturating_sub(1)),
                message,
            },
        })?;
        Ok(Self::from_validated(pos, lim))
    }

    /// Sign positions (m), without the sentinel.
    pub fn positions(&self) -> &[f64] {
        &self.pos[1..]
    }

    /// Speed limits (m/s), without the sentinel.
    pub fn limits(&self) -> &[f64] {
        &self.lim[1..]
    }

    /// The track as JSON in the reference `*_track.json` format (round-trips through
    /// [`Track::from_json_str`]).
    pub fn to_json(&self) -> String {
        let pos: Vec<Value> = std::iter::once(Value::Null)
            .chain(self.positions().iter().map(|&p| Value::from(p)))
            .collect();
        let kmh: Vec<f64> = self.lim.iter().map(|l| l * 3.6).collect();
        serde_json::to_string_pretty(&serde_json::json!({
            "speed_limit_positions_m": pos,
            "speed_limit_positions_note": "first entry is -inf (null here)",
            "speed_limits_m_s": self.lim,
            "speed_limits_km_h": kmh,
        }))
        .unwrap_or_default()
    }
}

impl Sensor for Track {
    #[inline]
    fn sense(&self, x: f64) -> SensorReading {
        let n = self.pos.len();
        // Largest index with pos[i] <= x; the sentinel guarantees one (index 0).
        let mut i = 0;
        for (k, &p) in self.pos.iter().enumerate().skip(1) {
            if p <= x {
                i = k;
            } else {
                break;
            }
        }
        let current = self.lim[i];
        let (l1, d1) = if i + 1 > n - 1 || self.pos[i + 1] - x > SENSOR_RANGE {
            (current, SENSOR_RANGE)
        } else {
            (self.lim[i + 1], self.pos[i + 1] - x)
        };
        let (l2, d2) = if i + 2 > n - 1 || self.pos[i + 2] - x > SENSOR_RANGE {
            (l1, SENSOR_RANGE)
        } else {
            (self.lim[i + 2], self.pos[i + 2] - x)
        };
        SensorReading {
            current_limit: current,
            future_limits: [l1, l2],
            future_distances: [d1, d2],
        }
    }
}

/// A problem with a sign list: the element it is about, if one (`(true, i)`: position `i`,
/// `(false, i)`: speed limit `i`), and what is wrong.
type SignFault = (Option<(bool, usize)>, String);

/// Checks a sign list; on failure returns which element and the problem.
fn validate(pos: &[f64], lim: &[f64]) -> Result<(), SignFault> {
    if pos.is_empty() {
        return Err((None, "the track has no speed-limit signs".into()));
    }
    if pos.len() != lim.len() {
        return Err((
            None,
            format!(
                "{} positions but {} speed limits: the lists must have the same length",
                pos.len(),
                lim.len()
            ),
        ));
    }
    for (i, &p) in pos.iter().enumerate() {
        if !p.is_finite() {
            return Err((Some((true, i)), format!("position {p} is not finite")));
        }
        if p > MAX_POSITION_M {
            return Err((
                Some((true, i)),
                format!("position {p:e} m is beyond {MAX_POSITION_M:e} m (10,000 km)"),
            ));
        }
        if i > 0 && p <= pos[i - 1] {
            return Err((
                Some((true, i)),
                format!(
                    "positions must be strictly increasing: {p} m follows {} m",
                    pos[i - 1]
                ),
            ));
        }
    }
    if pos[0] != 0.0 {
        return Err((
            Some((true, 0)),
            format!("the first sign must be at 0 m (found {} m)", pos[0]),
        ));
    }
    for (i, &l) in lim.iter().enumerate() {
        if !(l.is_finite() && l > 0.0) {
            return Err((
                Some((false, i)),
                format!("speed limit {l} must be a positive finite number"),
            ));
        }
        if !(MIN_LIMIT_M_S..=MAX_LIMIT_M_S).contains(&l) {
            return Err((
                Some((false, i)),
                format!(
                    "speed limit {l:e} m/s ({:e} km/h) is outside 1–250 km/h",
                    l * 3.6
                ),
            ));
        }
    }
    Ok(())
}

/// Finds the 1-based line on which element `index` of the array under `key` starts.
fn element_line(text: &str, key: &str, index: usize) -> Option<usize> {
    let quoted = format!("\"{key}\"");
    let start = text.find(&quoted)? + quoted.len();
    let bytes = text.as_bytes();
    let mut k = start + text[start..].find('[')? + 1;
    let (mut depth, mut seen) = (0usize, 0usize);
    let mut in_value = false;
    while k < bytes.len() {
        let c = bytes[k];
        match c {
            b'[' | b'{' => depth += 1,
            b']' | b'}' if depth == 0 => return None,
            b']' | b'}' => depth -= 1,
            b',' if depth == 0 => {
                seen += 1;
                in_value = false;
            }
            c if !c.is_ascii_whitespace() && depth == 0 && !in_value => {
                if seen == index {
                    return Some(text[..k].matches('\n').count() + 1);
                }
                in_value = true;
            }
            _ => {}
        }
        k += 1;
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_follow_the_float32_quirk() {
        let t = Track::preset("original").unwrap();
        assert_eq!(t.positions(), &[0.0, 250.0, 500.0, 750.0]);
        assert_eq!(t.limits()[0], 13.88888931274414);
        assert_eq!(
            Track::preset("paper").unwrap().limits()[1],
            (120f32 / 3.6f32) as f64
        );
        assert!(matches!(
            Track::preset("x"),
            Err(TrackError::UnknownPreset(_))
        ));
    }

    #[test]
    fn sensor_fill_rules() {
        let t = Track::new(vec![0.0, 100.0, 200.0, 400.0], vec![10.0, 20.0, 30.0, 40.0]).unwrap();
        let r = t.sense(0.0);
        assert_eq!(r.current_limit, 10.0);
        assert_eq!(r.future_limits, [20.0, 20.0]); // 200 m is out of range
        assert_eq!(r.future_distances, [100.0, 150.0]);
        let r = t.sense(60.0);
        assert_eq!(
            (r.future_limits, r.future_distances),
            ([20.0, 30.0], [40.0, 140.0])
        );
        // Nothing in range: both future limits repeat the current one.
        let r = t.sense(240.0);
        assert_eq!(
            (r.current_limit, r.future_limits, r.future_distances),
            (30.0, [30.0, 30.0], [150.0, 150.0])
        );
        // One sign in range: limit 2 repeats limit 1, distance 2 is the range.
        let r = t.sense(260.0);
        assert_eq!(
            (r.future_limits, r.future_distances),
            ([40.0, 40.0], [140.0, 150.0])
        );
        // None in range at the end.
        let r = t.sense(900.0);
        assert_eq!(
            (r.current_limit, r.future_limits, r.future_distances),
            (40.0, [40.0, 40.0], [150.0, 150.0])
        );
        // A sign exactly 150 m ahead is visible.
        assert_eq!(t.sense(250.0).future_distances[0], 150.0);
        assert_eq!(t.sense(250.0).future_limits[0], 40.0);
        // Behind the start: the sentinel, and the first sign ahead.
        let r = t.sense(-1.0);
        assert_eq!(
            (r.current_limit, r.future_limits[0], r.future_distances[0]),
            (10.0, 10.0, 1.0)
        );
    }

    #[test]
    fn json_errors_name_the_line() {
        let text = "{\n \"speed_limit_positions_m\": [\n  null,\n  0.0,\n  300.0,\n  200.0\n ],\n \"speed_limits_m_s\": [1, 1, 2, 3]\n}";
        let e = Track::from_json_str(text).unwrap_err();
        assert_eq!(
            e.to_string(),
            "line 6: positions must be strictly increasing: 200 m follows 300 m"
        );
        let e =
            Track::from_json_str("{\"speed_limit_positions_m\": [5.0], \"speed_limits_m_s\": [1]}")
                .unwrap_err();
        assert!(e.to_string().contains("first sign must be at 0 m"), "{e}");
        let e = Track::from_json_str(
            "{\"speed_limit_positions_m\": [0.0, 10],\n\"speed_limits_m_s\": [1, -2]}",
        )
        .unwrap_err();
        assert_eq!(
            e.to_string(),
            "line 2: speed limit -2 must be a positive finite number"
        );
        let e = Track::from_json_str(
            "{\"speed_limit_positions_m\": [0.0],\n\"speed_limits_m_s\": [0]}",
        )
        .unwrap_err();
        assert!(e.to_string().contains("positive"));
        let e = Track::from_json_str("{\"speed_limit_positions_m\": [0.0,\n").unwrap_err();
        assert!(matches!(e, TrackError::Parse { line: 2, .. }), "{e:?}");
        let e = Track::from_json_str("{\"speed_limits_m_s\": [1]}").unwrap_err();
        assert!(e.to_string().contains("speed_limit_positions_m"));
        let e = Track::from_json_str(
            "{\"speed_limit_positions_m\": [0, 1], \"speed_limits_m_s\": [1]}",
        )
        .unwrap_err();
        assert!(e.to_string().contains("same length"));
    }

    #[test]
    fn json_round_trip() {
        let t = Track::preset("paper").unwrap();
        assert_eq!(Track::from_json_str(&t.to_json()).unwrap(), t);
    }
}

/// The named track layouts of [`Track::preset`]; the default is `paper`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum Preset {
    /// 50/80/40/50 km/h, the environment's default.
    Original,
    /// 50/120/40/50 km/h, the paper's test drive.
    #[default]
    Paper,
}

impl Preset {
    pub const ALL: [Preset; 2] = [Preset::Original, Preset::Paper];

    pub fn name(self) -> &'static str {
        match self {
            Preset::Original => "original",
            Preset::Paper => "paper",
        }
    }

    /// The layout: signs at 0/250/500/750 m with the preset's limits.
    pub fn track(self) -> Result<Track, TrackError> {
        let limits: [f64; 4] = match self {
            Preset::Original => [50.0, 80.0, 40.0, 50.0],
            Preset::Paper => [50.0, 120.0, 40.0, 50.0],
        };
        Track::deterministic(&[0.0, 250.0, 500.0, 750.0], &limits)
    }
}

impl std::str::FromStr for Preset {
    type Err = TrackError;

    fn from_str(name: &str) -> Result<Preset, TrackError> {
        Preset::ALL
            .into_iter()
            .find(|p| p.name() == name)
            .ok_or_else(|| TrackError::UnknownPreset(name.to_string()))
    }
}

impl std::fmt::Display for Preset {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Where an environment's tracks come from (what `--preset`, `--seed` and `--track` select).
#[derive(Debug, Clone, PartialEq)]
pub enum TrackSource {
    /// A named layout (see [`Track::preset`]).
    Preset(Preset),
    /// Random tracks after `seed(N)`, a new one at every reset.
    Seed(u64),
    /// A `*_track.json` file.
    File(std::path::PathBuf),
}

impl TrackSource {
    /// Builds the environment; errors name the file (and line) or preset.
    pub fn env(&self, cfg: crate::EnvConfig) -> Result<crate::Env, TrackSourceError> {
        let file = |path: &std::path::Path, source| TrackSourceError::File {
            path: path.to_path_buf(),
            source,
        };
        Ok(match self {
            TrackSource::Preset(p) => crate::Env::fixed(p.track()?, cfg),
            TrackSource::Seed(seed) => crate::Env::random(*seed, cfg),
            TrackSource::File(path) => {
                let text =
                    std::fs::read_to_string(path).map_err(|e| file(path, TrackFileError::Io(e)))?;
                let track = Track::from_json_str(&text)
                    .map_err(|e| file(path, TrackFileError::Track(e)))?;
                crate::Env::fixed(track, cfg)
            }
        })
    }

    /// Short description for logs and metadata (`preset:paper`, `seed:2`, `file:x.json`).
    pub fn describe(&self) -> String {
        match self {
            TrackSource::Preset(n) => format!("preset:{n}"),
            TrackSource::Seed(s) => format!("seed:{s}"),
            TrackSource::File(p) => format!("file:{}", p.display()),
        }
    }
}
